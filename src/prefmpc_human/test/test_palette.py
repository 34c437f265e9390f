"""The page's colours stay distinct for colour-blind readers: every pair drawn together, run
through a simulation of deuteranopia (and of protanopia and tritanopia: Machado et al.'s model,
severity 100, as colorspacious implements it), differs by at least MIN_DELTA_E in CAM02-UCS."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from colorspacious import cspace_convert, deltaE

from prefmpc_human import palette

MIN_DELTA_E = 12.0  # CAM02-UCS; about 2 is a just-noticeable difference
MIN_FILL_DELTA_E = 4.0  # the light band against the background it lies on
DEFICIENCIES = ("deuteranomaly", "protanomaly", "tritanomaly")


def rgb(colour: str) -> np.ndarray:
    """An sRGB colour in [0, 1]; rgba() fills are composited on the page's background."""
    if colour.startswith("#"):
        return np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0
    r, g, b, a = (float(v) for v in re.findall(r"[\d.]+", colour))
    return a * np.array([r, g, b]) / 255.0 + (1 - a) * rgb(palette.BACKGROUND)


def seen_with(deficiency: str, colour: str) -> np.ndarray:
    space = {"name": "sRGB1+CVD", "cvd_type": deficiency, "severity": 100}
    return np.clip(cspace_convert(rgb(colour), space, "sRGB1"), 0.0, 1.0)


# what one plot draws together: its lines, the band, the limits, the background
TOGETHER = {
    "outputs": [*palette.SERIES, palette.NORM, palette.BAND_FILL, palette.BACKGROUND],
    "inputs": [*palette.SERIES[:3], palette.LIMITS, palette.BACKGROUND],
    "measure": [palette.MEASURE, palette.BACKGROUND],
    "focus": [palette.FOCUS, palette.BACKGROUND],
    "history": [palette.TEXT, palette.WITHDRAWN, palette.BACKGROUND],
}
PAIRS = sorted(
    {
        (name, a, b)
        for name, colours in TOGETHER.items()
        for a, b in itertools.combinations(colours, 2)
    }
)


@pytest.mark.parametrize("deficiency", DEFICIENCIES)
@pytest.mark.parametrize(("plot", "first", "second"), PAIRS)
def test_colours_drawn_together_stay_distinct(deficiency, plot, first, second):
    light = {first, second} == {palette.BAND_FILL, palette.BACKGROUND}
    seen = deltaE(seen_with(deficiency, first), seen_with(deficiency, second), input_space="sRGB1")
    least = MIN_FILL_DELTA_E if light else MIN_DELTA_E
    assert seen >= least, f"{plot}: {first} vs {second} under {deficiency}: {seen:.1f}"


def test_the_simulation_confuses_what_deuteranopes_confuse():
    """The check has teeth: red and green, far apart for most readers, nearly merge."""
    red, green = "#D62728", "#2CA02C"  # plotly's default red and green
    normal = deltaE(rgb(red), rgb(green), input_space="sRGB1")
    assert normal > 40.0
    assert deltaE(*(seen_with("deuteranomaly", c) for c in (red, green)), input_space="sRGB1") < (
        MIN_DELTA_E
    )


def test_every_series_has_its_own_dash_pattern():
    assert len(set(palette.DASHES)) == len(palette.DASHES) == len(palette.SERIES)
