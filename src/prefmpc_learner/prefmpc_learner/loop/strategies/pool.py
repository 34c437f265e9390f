"""Pool-based AL (alg:poolAL): the ``n_k`` pool pairs of best acquisition score each iteration;
the score is ``query.acquisition`` (`prefmpc_learner.loop.acquisitions`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.loop.strategies.base import Strategy, take
from prefmpc_learner.registries import ACQUISITIONS

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["PoolBased"]


class PoolBased(Strategy):
    name = "pool"

    def __init__(self, config: ALConfig) -> None:
        super().__init__(config)
        self.acquisition = ACQUISITIONS.load(config.query.acquisition)(config)

    def needs_posterior(self, config: ALConfig) -> bool:
        return bool(self.acquisition.needs_posterior)

    def new_pairs(self, loop: ALLoop, k: int, pool_ids: list[int]) -> Steps:
        if not pool_ids:
            return None
        yield from ()
        return take(pool_ids, self.acquisition.pick(loop, pool_ids, self.config.sizes.n_k))
