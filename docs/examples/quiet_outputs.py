"""A labeller of one's own: "quiet_outputs", the run whose chosen output moves least wins.

Use it by import path wherever a labeller name is taken, with this folder on the Python path:
``prefmpc experiment --oracle quiet_outputs:make``, or in Python
``run_direct(..., oracle="quiet_outputs:make")``.
The factory ``make(context)`` gets the plant, eps, the steps N, a numpy Generator and the
options; it returns an object with ``compare(first, second)`` (1.0, 0.0 or 0.5) and
``describe()``. Deriving from `ScoredTaste` gives the batched score, the ceiling and every
person model (temperature, tie_band, near_tie, flip_prob) for free.
"""

from __future__ import annotations

import numpy as np

from prefmpc_learner.labellers.options import output_index, read_options
from prefmpc_learner.labellers.protocol import LabellerContext
from prefmpc_learner.labellers.scored import RELATIVE, ScoredTaste


class QuietOutputs(ScoredTaste):
    """Score: the total variation sum_t |y_j,t+1 - y_j,t| of one output (lower is better)."""

    name = "quiet_outputs"
    summary = "the run whose chosen output travels the shortest path wins"
    scale = RELATIVE  # one just noticeable difference: a path 10% longer

    def __init__(self, C, output, noise=None, rng=None):
        super().__init__(noise, rng)
        self.c = np.asarray(C, dtype=float)[output]
        self.output = output

    def score_arrays(self, x, u):
        y = x @ self.c  # (B, N+1): the chosen output of every run
        return np.abs(np.diff(y, axis=1)).sum(axis=1)

    def options(self):
        return {"output": self.output}


def make(context: LabellerContext) -> QuietOutputs:
    own, noise = read_options(context, QuietOutputs.name, {"output": 0})
    output = output_index(context.plant, own["output"], QuietOutputs.name)
    return QuietOutputs(context.plant.C, output, noise, context.rng)
