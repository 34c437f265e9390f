"""Taste "input_peak": a run whose inputs pass a peak limit always loses; then the first to
settle wins.

The limit is ``fraction`` (default 0.5) of each input's largest magnitude allowed by the plant
(max(|u_min|, |u_max|) per input; actuators worn by full strokes, a supply that must stay
below half load). A run in which any |u_i| exceeds its limit at any step loses to every run
that stays within, whatever the person model (only a flip can reverse it); between runs of one
class the paper's settling time kappa_eps decides (one JND is one step), then the smaller
largest |u_i| / limit_i, else a tie. Score: kappa_eps + (N+1) if the run passes the limit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import number, read_options
from prefmpc_learner.labellers.protocol import Band, LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste, by_class
from prefmpc_learner.metrics import settling_time

__all__ = ["InputPeak", "make"]


class InputPeak(ScoredTaste):
    """An input peak limit, then settling (module docstring)."""

    name = "input_peak"
    summary = "a run whose inputs pass half their range always loses; then the first to settle"
    held_out = True

    def __init__(
        self,
        C: np.ndarray,
        eps: float,
        limit: np.ndarray,
        n_steps: int,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.eps, self.n_steps = np.asarray(C, float), float(eps), int(n_steps)
        self.limit = np.asarray(limit, dtype=float)

    def peak(self, u: np.ndarray) -> np.ndarray:
        """max over steps and inputs of |u_i| / limit_i, (B,)."""
        return (np.abs(u) / self.limit).max(axis=(-2, -1))

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if u.shape[1] > self.n_steps:
            raise ValueError(
                f"labeller {self.name!r} was made for runs of at most "
                f"{self.n_steps} steps, got {u.shape[1]}"
            )
        kappa = np.asarray(settling_time(x @ self.C.T, None, self.eps), dtype=float)
        return kappa + (self.n_steps + 1) * (self.peak(u) > 1.0)

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.peak(u)

    def difference(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        limit = self.n_steps + 1
        return by_class(first >= limit, second >= limit, second - first)

    def options(self) -> dict[str, Any]:
        return {"limit": self.limit.tolist(), "eps": self.eps}

    def band(self) -> Band:
        return {"kind": "norm", "eps": self.eps, "caption": f"||y||_2 <= {self.eps:g}"}


def make(context: LabellerContext) -> InputPeak:
    own, noise = read_options(context, InputPeak.name, {"fraction": 0.5})
    fraction = number(own["fraction"], "fraction", InputPeak.name, positive=True)
    if fraction > 1.0:
        raise ValueError(f"labeller {InputPeak.name!r}: fraction must be in (0, 1], got {fraction}")
    plant = context.plant
    reach = np.maximum(
        np.abs(np.asarray(plant.u_min, float)), np.abs(np.asarray(plant.u_max, float))
    )
    if not np.all(np.isfinite(reach) & (reach > 0.0)):
        raise ValueError(f"labeller {InputPeak.name!r}: needs finite, nonzero input bounds")
    return InputPeak(plant.C, context.eps, fraction * reach, context.n_steps, noise, context.rng)
