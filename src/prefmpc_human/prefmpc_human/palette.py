"""The labelling page's colours, in one place: the page gets them as JSON, and a test checks that
every pair drawn together stays distinct under simulated colour-vision deficiencies.

Series colours are from Okabe and Ito's palette for colour-blind readers; every series also has
its own dash pattern, so that no reading relies on colour alone.
"""

from __future__ import annotations

SERIES = ("#E69F00", "#56B4E9", "#000000", "#0072B2")
"""Lines of one plot, in order (y1, y2, y3, ...; u1, u2, ...): orange, sky blue, black, blue
(chosen by test_palette's measure: the set whose closest pair, under each simulated deficiency,
is farthest apart)."""
DASHES = ("solid", "dash", "dot", "dashdot")
"""The dash pattern of each series, the same order."""
NORM = "#882255"
"""The ||y||_2 line drawn with a band on the norm (wine, thick)."""
BAND_FILL = "rgba(0, 158, 115, 0.16)"
"""The settling band (bluish green, light)."""
LIMITS = "#882255"
"""The input limits (wine, dashed; never in a plot with the norm)."""
MEASURE = "#0072B2"
"""The learner's progress measure."""
FOCUS = "#0072B2"
"""The outline of the control that has the keyboard focus."""
BACKGROUND = "#FFFFFF"
TEXT = "#222222"
WITHDRAWN = "#6B6B6B"
"""Text of a withdrawn answer in the history (also struck through)."""


def palette() -> dict[str, object]:
    """Every colour the page uses, by role (what the page's script reads)."""
    return {
        "series": list(SERIES),
        "dashes": list(DASHES),
        "norm": NORM,
        "band_fill": BAND_FILL,
        "limits": LIMITS,
        "measure": MEASURE,
        "focus": FOCUS,
        "background": BACKGROUND,
        "text": TEXT,
        "withdrawn": WITHDRAWN,
    }
