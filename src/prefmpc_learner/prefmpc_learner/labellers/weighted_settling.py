"""Taste "weighted_settling": the weighted mean of every output's own settling time.

kappa_j = the first step from which |y_j| <= eps to the end (N if never), per output; score
sum_j w_j kappa_j / sum_j w_j in steps (one JND is one step), weights by the option ``weights``
(one per output, >= 0, not all 0; default all 1: every output's settling counts alike, where the
paper's rule reads only the norm of the output vector). Equal scores: the smaller
max_i ||u_i||_inf wins; equal both: a tie.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.labellers.measures import outputs, per_output_settling
from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import read_options
from prefmpc_learner.labellers.protocol import Band, LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste

__all__ = ["WeightedSettling", "make"]


class WeightedSettling(ScoredTaste):
    """Weighted per-output settling (module docstring)."""

    name = "weighted_settling"
    summary = "the smallest weighted mean of the outputs' own settling times wins (option weights)"

    def __init__(
        self,
        C: np.ndarray,
        eps: float,
        weights: np.ndarray,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.eps = np.asarray(C, float), float(eps)
        try:
            w = np.asarray(weights, dtype=float)
        except (TypeError, ValueError):
            w = np.full(0, np.nan)
        if w.shape != (self.C.shape[0],) or np.any(~np.isfinite(w)) or np.any(w < 0) or not w.sum():
            raise ValueError(
                f"labeller {self.name!r}: weights must be {self.C.shape[0]} numbers "
                f">= 0, not all 0, got {weights!r}"
            )
        self.weights = w / w.sum()

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return per_output_settling(outputs(x, self.C), self.eps) @ self.weights

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.abs(u).max(axis=(-2, -1))

    def options(self) -> dict[str, Any]:
        return {"weights": self.weights.tolist(), "eps": self.eps}

    def band(self) -> Band:
        outputs_read = np.flatnonzero(self.weights).tolist()
        return {
            "kind": "per_output",
            "eps": self.eps,
            "outputs": outputs_read,
            "caption": f"each output within +-{self.eps:g}",
        }


def make(context: LabellerContext) -> WeightedSettling:
    ny = int(np.shape(context.plant.C)[0])
    own, noise = read_options(context, WeightedSettling.name, {"weights": [1.0] * ny})
    return WeightedSettling(context.plant.C, context.eps, own["weights"], noise, context.rng)
