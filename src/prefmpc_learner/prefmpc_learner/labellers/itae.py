"""Taste "itae": the smaller time-weighted absolute error (ITAE) wins.

ITAE = sum_{t=1}^{N} t ||y_t / s_y||_1 (t in steps, the outputs on the plant's scales s_y,
`options.Units`): an error late in the run costs more than the same error early, the classic
criterion for a fast, well damped response. Inputs do not count. Equal values: a tie. One JND:
a value 10% higher.
"""

from __future__ import annotations

import numpy as np

from prefmpc_learner.labellers.measures import outputs
from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import Units, read_options
from prefmpc_learner.labellers.protocol import LabellerContext
from prefmpc_learner.labellers.scored import RELATIVE, ScoredTaste

__all__ = ["Itae", "make"]


class Itae(ScoredTaste):
    """Time-weighted absolute error (module docstring)."""

    name = "itae"
    summary = "the smaller time-weighted absolute output error (ITAE) wins"
    scale = RELATIVE
    held_out = True

    def __init__(
        self,
        C: np.ndarray,
        units: Units,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.units = np.asarray(C, float), units

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        error = np.abs(outputs(x[:, 1:], self.C) / self.units.y).sum(axis=-1)
        return error @ np.arange(1.0, error.shape[1] + 1.0)


def make(context: LabellerContext) -> Itae:
    _, noise = read_options(context, Itae.name, {})
    return Itae(context.plant.C, Units.of(context.plant), noise, context.rng)
