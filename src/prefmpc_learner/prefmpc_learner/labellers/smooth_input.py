"""Taste "smooth_input": the run with the smoother inputs that still regulates wins.

J = sum_{t=0}^{N-1} ||(u_t - u_{t-1}) / s_u||^2 + w sum_{t=1}^{N} ||y_t / s_y||^2, with
u_{-1} = 0 (the first move counts) and the plant's scales s_u, s_y (`options.Units`); the
option ``output_weight`` w (default 1) keeps "do nothing" from being the smoothest. The
smaller J wins; equal costs: a tie. One JND: a cost 10% higher.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.labellers.measures import outputs
from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import Units, number, read_options
from prefmpc_learner.labellers.protocol import LabellerContext
from prefmpc_learner.labellers.scored import RELATIVE, ScoredTaste

__all__ = ["SmoothInput", "make"]


class SmoothInput(ScoredTaste):
    """Input rate plus regulation (module docstring)."""

    name = "smooth_input"
    summary = "the smaller sum of squared input steps (plus the outputs' energy) wins"
    scale = RELATIVE

    def __init__(
        self,
        C: np.ndarray,
        output_weight: float,
        units: Units,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.output_weight, self.units = np.asarray(C, float), float(output_weight), units

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        v = u / self.units.u
        rate = np.diff(v, axis=1, prepend=0.0)
        y = outputs(x[:, 1:], self.C) / self.units.y
        return (rate**2).sum(axis=(1, 2)) + self.output_weight * (y**2).sum(axis=(1, 2))

    def options(self) -> dict[str, Any]:
        return {"output_weight": self.output_weight}


def make(context: LabellerContext) -> SmoothInput:
    own, noise = read_options(context, SmoothInput.name, {"output_weight": 1.0})
    return SmoothInput(
        context.plant.C,
        number(own["output_weight"], "output_weight", SmoothInput.name),
        Units.of(context.plant),
        noise,
        context.rng,
    )
