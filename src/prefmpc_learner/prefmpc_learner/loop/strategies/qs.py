"""Query-synthesis AL (alg:queryAL): each iteration a new state and a pair of runs from it, an
opponent against the current learned MPC theta^{k-1}; the state rule is ``query.qs_x0``
(`prefmpc_learner.loop.qs_states`). The pool joins the loop only as a label model's
unlabelled data: query synthesis asks about its own pairs."""

from __future__ import annotations

from typing import TYPE_CHECKING

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.loop.strategies.base import Strategy
from prefmpc_learner.registries import QS_STATES

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["QuerySynthesis"]


class QuerySynthesis(Strategy):
    name = "qs"

    def __init__(self, config: ALConfig) -> None:
        super().__init__(config)
        self.rule = QS_STATES.load(config.query.qs_x0)(config)

    def uses_pool(self) -> bool:
        return self.config.fit.label_model != "none"

    def needs_posterior(self, config: ALConfig) -> bool:
        return bool(self.rule.needs_posterior)

    def new_pairs(self, loop: ALLoop, k: int, pool_ids: list[int]) -> Steps:
        return (yield from self.rule.synthesize(loop, k))
