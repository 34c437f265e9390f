"""`StateRule`: query synthesis's step (alg:queryAL). Built from the run's `ALConfig`;
`synthesize` adds the iteration's state(s) to the loop, yields the simulations it needs and
returns the id of the one new pair (opponent first, theta^{k-1} second). The opponents are the
controllers of C^{k-1} but theta^{k-1} (a pair of identical runs carries no information)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from prefmpc_learner.config.al_config import ALConfig

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["StateRule", "opponents"]


class StateRule:
    needs_posterior: ClassVar[bool] = False

    def __init__(self, config: ALConfig) -> None:
        self.config = config

    def synthesize(self, loop: ALLoop, k: int) -> Steps:
        raise NotImplementedError


def opponents(loop: ALLoop) -> tuple[str, list[str]]:
    """(theta^{k-1}'s controller id, the other controllers of C^{k-1})."""
    current = loop.history[-1].controller_id
    return current, [c for c in loop.controllers if c != current]
