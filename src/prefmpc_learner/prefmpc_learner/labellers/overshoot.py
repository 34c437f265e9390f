"""Taste "no_overshoot": a run that overshoots always loses; then the first to settle wins.

An output overshoots when it goes past the target (0) on the far side of where it started by
more than ``bound`` (output units, default eps; an output that starts within eps of the target
overshoots when it leaves that band: `measures.overshoot`). A run in which any output
overshoots loses to every run in which none does, whatever the person model (only a flip can
reverse it); between runs of one class the paper's settling time kappa_eps decides (one JND is
one step), then the smaller largest overshoot relative to the output's scale, else a tie.
Score: kappa_eps + (N+1) if the run overshoots, so the score orders runs as the taste does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.labellers.measures import outputs, overshoot
from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import Units, number, read_options
from prefmpc_learner.labellers.protocol import Band, LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste, by_class
from prefmpc_learner.metrics import settling_time

__all__ = ["NoOvershoot", "make"]


class NoOvershoot(ScoredTaste):
    """No overshoot, then settling (module docstring)."""

    name = "no_overshoot"
    summary = "a run whose outputs overshoot the target always loses; then the first to settle"

    def __init__(
        self,
        C: np.ndarray,
        eps: float,
        bound: float,
        n_steps: int,
        units: Units,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.eps, self.bound = np.asarray(C, float), float(eps), float(bound)
        self.n_steps, self.units = int(n_steps), units

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if u.shape[1] > self.n_steps:
            raise ValueError(
                f"labeller {self.name!r} was made for runs of at most "
                f"{self.n_steps} steps, got {u.shape[1]}"
            )
        y = outputs(x, self.C)
        kappa = np.asarray(settling_time(y, None, self.eps), dtype=float)
        crossed = (overshoot(y, self.eps) > self.bound).any(axis=-1)
        return kappa + (self.n_steps + 1) * crossed

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return (overshoot(outputs(x, self.C), self.eps) / self.units.y).max(axis=-1)

    def difference(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        limit = self.n_steps + 1
        return by_class(first >= limit, second >= limit, second - first)

    def options(self) -> dict[str, Any]:
        return {"bound": self.bound, "eps": self.eps}

    def band(self) -> Band:
        return {"kind": "norm", "eps": self.eps, "caption": f"||y||_2 <= {self.eps:g}"}


def make(context: LabellerContext) -> NoOvershoot:
    own, noise = read_options(context, NoOvershoot.name, {"bound": context.eps})
    return NoOvershoot(
        context.plant.C,
        context.eps,
        number(own["bound"], "bound", NoOvershoot.name),
        context.n_steps,
        Units.of(context.plant),
        noise,
        context.rng,
    )
