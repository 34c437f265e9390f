"""All labels ("full"): D^0 and the whole pool labelled, one fit, the experiment's reference.

Learned like an AL run's first steps: the paper recipe fits theta^0 on D^0 first (the warm
start of its second fit, `Recipe.prime`), then the recipe learns once on every label; with the
policy search, searched ``iterations + 1`` times, each search's pick the next one's incumbent,
as an AL run's last theta is (the same selection with the same budget).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from prefmpc_learner.loop.strategies.base import Strategy

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["AllLabels"]


class AllLabels(Strategy):
    name = "full"
    in_graph = False

    def script(self, loop: ALLoop) -> Steps:
        labeled, pool_ids = yield from loop.start(with_pool=True)
        loop.recipe.prime(loop)
        yield from loop.label(pool_ids, last=True)
        yield from loop.learn(0, labeled + pool_ids, searches=self.config.sizes.iterations + 1)
