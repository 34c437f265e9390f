"""Taste "output_settling": the run whose one chosen output settles first wins.

kappa_j = the first step from which |y_j| <= eps to the end (N if it never settles), for the
output j of the option ``output`` (an index from 0 or an output name; default the first
output). Equal settling times: the smaller max_i ||u_i||_inf wins; equal both: a tie. Score:
kappa_j in steps (one JND is one step). The other outputs do not matter at all: a person who
watches one position, one temperature, one level.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.labellers.measures import outputs, per_output_settling
from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import output_index, output_names, read_options
from prefmpc_learner.labellers.protocol import Band, LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste

__all__ = ["OutputSettling", "make"]


class OutputSettling(ScoredTaste):
    """Settling of one output (module docstring)."""

    name = "output_settling"
    summary = "the first run whose chosen output (option output, default the first) settles wins"

    def __init__(
        self,
        C: np.ndarray,
        eps: float,
        output: int,
        output_name: str = "",
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.C, self.eps, self.output = np.asarray(C, float), float(eps), int(output)
        self.output_name = output_name or f"y{self.output + 1}"

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        y = outputs(x, self.C[self.output : self.output + 1])
        return per_output_settling(y, self.eps)[:, 0].astype(float)

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.abs(u).max(axis=(-2, -1))

    def options(self) -> dict[str, Any]:
        return {"output": self.output, "output_name": self.output_name, "eps": self.eps}

    def band(self) -> Band:
        return {
            "kind": "per_output",
            "eps": self.eps,
            "outputs": [self.output],
            "caption": f"|{self.output_name}| <= {self.eps:g}",
        }


def make(context: LabellerContext) -> OutputSettling:
    own, noise = read_options(context, OutputSettling.name, {"output": 0})
    j = output_index(context.plant, own["output"], OutputSettling.name)
    name = output_names(context.plant)[j]
    return OutputSettling(context.plant.C, context.eps, j, name, noise, context.rng)
