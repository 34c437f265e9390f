"""The paper's form of query synthesis: one new state x_0^k (by the rule's `state`), one
opponent drawn uniformly from C^{k-1} minus theta^{k-1}."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.loop.qs_states.base import StateRule, opponents

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["OneState"]


class OneState(StateRule):
    def state(self, loop: ALLoop) -> np.ndarray:
        """x_0^k (from the loop's generator)."""
        raise NotImplementedError

    def synthesize(self, loop: ALLoop, k: int) -> Steps:
        current, choices = opponents(loop)
        sid = f"{loop.name}/x{k}"
        loop.states[sid] = self.state(loop)
        other = choices[int(loop.rng.integers(len(choices)))]
        new_ids = loop.add_pairs([((other, sid), (current, sid))])
        yield from loop.simulate([key for i in new_ids for key in loop.pairs[i]])
        return new_ids
