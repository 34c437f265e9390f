"""The (state, opponent) of largest expected information gain (BALD) under the posterior, among
``query.qs_x0_candidates`` uniform states "<name>/x<k>c<j>" and every opponent; each candidate
pair is simulated (prefmpc recipe)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.fit.information import bald
from prefmpc_learner.loop.qs_states.base import StateRule, opponents

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps
    from prefmpc_learner.loop.problem import TrajKey

__all__ = ["Uncertain"]


class Uncertain(StateRule):
    needs_posterior = True

    def extra_opponents(self, loop: ALLoop, current: str) -> list[str]:
        """Opponents beside C^{k-1} (none here)."""
        return []

    def best(self, loop: ALLoop, pairs: list[tuple[TrajKey, TrajKey]]) -> int:
        """The candidate pair to ask."""
        return int(np.argmax(bald(loop.logits(pairs))))

    def synthesize(self, loop: ALLoop, k: int) -> Steps:
        problem = loop.problem
        current, choices = opponents(loop)
        sids = [f"{loop.name}/x{k}c{j}" for j in range(self.config.query.qs_x0_candidates)]
        xs = problem.x0_min + loop.rng.random((len(sids), problem.nx)) * (
            problem.x0_max - problem.x0_min
        )
        loop.states.update({s: x for s, x in zip(sids, xs, strict=True)})
        choices += self.extra_opponents(loop, current)
        yield from loop.simulate([(c, s) for s in sids for c in (*choices, current)])
        pairs = [((c, s), (current, s)) for s in sids for c in choices]
        return loop.add_pairs([pairs[self.best(loop, pairs)]])
