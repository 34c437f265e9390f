"""Random sampling: ``n_k`` pool pairs drawn uniformly each iteration (the paper's baseline)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from prefmpc_learner.loop.selection import select_random
from prefmpc_learner.loop.strategies.base import Strategy, take

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["RandomSampling"]


class RandomSampling(Strategy):
    name = "random"

    def new_pairs(self, loop: ALLoop, k: int, pool_ids: list[int]) -> Steps:
        if not pool_ids:
            return None
        yield from ()
        return take(pool_ids, select_random(len(pool_ids), self.config.sizes.n_k, loop.rng))
