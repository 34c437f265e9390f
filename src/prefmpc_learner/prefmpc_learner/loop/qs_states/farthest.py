"""x_0^k farthest from the initial states of the labelled pairs (eq:greedy_dist), over the box
corners and ``query.qs_candidates`` uniform states (`selection.farthest_point`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.loop.qs_states.one_state import OneState
from prefmpc_learner.loop.selection import farthest_point

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["Farthest"]


class Farthest(OneState):
    def state(self, loop: ALLoop) -> np.ndarray:
        problem = loop.problem
        x_data = np.stack([loop.states[loop.pairs[i][0][1]] for i in sorted(loop.labels)])
        return farthest_point(x_data, problem.x0_min, problem.x0_max, loop.rng,
                              self.config.query.qs_candidates)  # fmt: skip
