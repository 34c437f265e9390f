"""x_0^k uniform in X0 (the ablation of eq:greedy_dist)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.loop.qs_states.one_state import OneState

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["Uniform"]


class Uniform(OneState):
    def state(self, loop: ALLoop) -> np.ndarray:
        lo, hi = loop.problem.x0_min, loop.problem.x0_max
        return lo + loop.rng.random(loop.problem.nx) * (hi - lo)
