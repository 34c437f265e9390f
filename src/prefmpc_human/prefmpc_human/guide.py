"""The human labeller's description (a Labeller's `describe()`, PLAN.md): a person at the page,
with the settling band of a guide the page draws for them, or none.

The guide is a labeller whose band the person may look at, not a rule they must follow: the
paper's rule (||y||_2 <= eps, the learner's own evaluation) by default, or "none" for no band.
"""

from __future__ import annotations

from typing import Any

GUIDES = ("paper", "none")
"""The guides the page can draw: the paper's rule, or no band."""


def guide_description(guide: str, eps: float) -> dict[str, Any] | None:
    """The description of the guide `guide` (None for "none"); ValueError for another name."""
    if guide == "none":
        return None
    if guide == "paper":
        from prefmpc_learner.labellers.paper import describe

        return describe(eps)
    raise ValueError(f"guide must be one of {GUIDES}, got {guide!r}")


def human_description(guide: str, eps: float) -> dict[str, Any]:
    """The human node's own description: a person, with the guide's band (or no band)."""
    described = guide_description(guide, eps)
    summary = "a person at the labelling page, by their own judgement"
    if described is not None and described.get("band"):
        summary += f"; the plots shade the band of {described['name']}: {described['summary']}"
    return {
        "name": "human",
        "summary": summary,
        "band": None if described is None else described.get("band"),
    }
