"""Taste "deadline": a lexicographic rule, settle by a deadline first, then the least effort.

A run meets the deadline when its outputs settle (the paper's kappa_eps, ||y||_2 <= eps) by
step ``deadline`` (default N/3). A run that meets it beats every run that does not, whatever
the person model (only a flip can reverse it). Between two that meet it, the smaller input
energy E = sum_t ||u_t / s_u||^2 (`options.Units`) wins (one JND: 10% more energy); between two
that miss it, the earlier settling wins (one JND: one step), then the smaller E; else a tie.
Score: E / (1 + E) in [0, 1) for a run that meets the deadline, 1 + kappa_eps for one that
misses it, so the score orders runs as the taste does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import Units, read_options
from prefmpc_learner.labellers.protocol import Band, LabellerContext
from prefmpc_learner.labellers.scored import RELATIVE, ScoredTaste, by_class
from prefmpc_learner.metrics import settling_time

__all__ = ["Deadline", "make"]


class Deadline(ScoredTaste):
    """Settle by the deadline, then the least effort (module docstring)."""

    name = "deadline"
    summary = "settle by a deadline (default N/3 steps) first, then the least input energy"
    held_out = True

    def __init__(
        self,
        C: np.ndarray,
        eps: float,
        deadline: int,
        units: Units,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.eps, self.deadline, self.units = (
            np.asarray(C, float),
            float(eps),
            deadline,
            units,
        )

    def energy(self, u: np.ndarray) -> np.ndarray:
        return ((u / self.units.u) ** 2).sum(axis=(1, 2))

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        kappa = np.asarray(settling_time(x @ self.C.T, None, self.eps), dtype=float)
        energy = self.energy(u)
        return np.where(kappa <= self.deadline, energy / (1.0 + energy), 1.0 + kappa)

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.energy(u)

    def difference(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        first, second = np.asarray(first, float), np.asarray(second, float)
        met_first, met_second = first < 1.0, second < 1.0
        # E = s / (1 - s) for a run that met the deadline (the score's inverse)
        e_first = first / np.where(met_first, 1.0 - first, 1.0)
        e_second = second / np.where(met_second, 1.0 - second, 1.0)
        within = np.where(met_first, RELATIVE.difference(e_first, e_second), second - first)
        return by_class(~met_first, ~met_second, within)

    def options(self) -> dict[str, Any]:
        return {"deadline": self.deadline, "eps": self.eps}

    def band(self) -> Band:
        return {
            "kind": "norm",
            "eps": self.eps,
            "caption": f"||y||_2 <= {self.eps:g} by step {self.deadline}",
        }


def make(context: LabellerContext) -> Deadline:
    own, noise = read_options(context, Deadline.name, {"deadline": context.n_steps // 3})
    deadline = own["deadline"]
    if (
        isinstance(deadline, bool)
        or not isinstance(deadline, int | np.integer)
        or not (0 <= deadline < context.n_steps)
    ):
        raise ValueError(
            f"labeller {Deadline.name!r}: deadline must be a step in "
            f"0..{context.n_steps - 1}, got {deadline!r}"
        )
    return Deadline(
        context.plant.C, context.eps, int(deadline), Units.of(context.plant), noise, context.rng
    )
