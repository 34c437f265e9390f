"""The human labeller's description (a Labeller's `describe()`, PLAN.md): a person at the page,
with the settling band of a guide the page draws for them, or none.

The guide is a labeller of `prefmpc_learner.registries.LABELLERS` whose band the person may
look at, not a rule they must follow: the paper's rule (||y||_2 <= eps, the learner's own
evaluation) by default, any other registered taste (a taste without a band draws none), or
"none" for no band.
"""

from __future__ import annotations

from typing import Any

import numpy as np

NO_GUIDE = "none"


def guide_description(guide: str, plant: Any, eps: float, n_steps: int) -> dict[str, Any] | None:
    """The description of the labeller `guide` on this plant (None for "none"); ValueError
    naming `guide` if it is no labeller."""
    if guide == NO_GUIDE:
        return None
    from prefmpc_learner.labellers.build import make_labeller
    from prefmpc_learner.labellers.protocol import LabellerContext

    context = LabellerContext(plant, eps, n_steps, np.random.default_rng(0))
    return dict(make_labeller(guide, context).describe())


def human_description(guide: str, plant: Any, eps: float, n_steps: int) -> dict[str, Any]:
    """The human node's own description: a person, with the guide's band (or no band)."""
    described = guide_description(guide, plant, eps, n_steps)
    summary = "a person at the labelling page, by their own judgement"
    band = None if described is None else described.get("band")
    if described is not None and band:
        summary += f"; the plots shade the band of {described['name']}: {described['summary']}"
    return {"name": "human", "summary": summary, "band": band}
