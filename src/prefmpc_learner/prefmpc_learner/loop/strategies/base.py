"""`Strategy`: what an AL strategy decides, and the script most strategies share.

A strategy is built from the run's `ALConfig` and drives an `ALLoop` through its `script`:
the default is alg:ALloop (D^0, theta^0, then ``iterations`` times: new pairs, their labels,
a refit), where `new_pairs` is the strategy's own step. A strategy only decides; the loop
simulates, labels (through its driver) and learns.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from prefmpc_learner.config.al_config import ALConfig

if TYPE_CHECKING:
    import numpy as np

    from prefmpc_learner.loop.al_loop import ALLoop, Steps
    from prefmpc_learner.loop.problem import Problem

__all__ = ["Strategy"]


class Strategy:
    """An AL strategy (alg:ALloop with its own step `new_pairs`).

    Class attributes: ``name`` (its registered name), ``in_graph`` (a graph run can take it;
    "full" labels every pool pair and is an experiment's reference only), ``peer`` (it learns
    no objective: the experiment runs it once per noise level, not once per recipe).
    """

    name: ClassVar[str] = ""
    in_graph: ClassVar[bool] = True
    peer: ClassVar[bool] = False

    def withdraw_refusal(self) -> str | None:
        """Why no label of this strategy's runs can be taken back (None: they can)."""
        return None

    def __init__(self, config: ALConfig) -> None:
        self.config = config

    @classmethod
    def loop(
        cls, problem: Problem, config: ALConfig, rng: np.random.Generator, name: str | None = None
    ) -> Any:
        """The loop that runs this strategy (an `ALLoop`; a peer's is its own)."""
        from prefmpc_learner.loop.al_loop import ALLoop

        return ALLoop(problem, cls(config), config, rng, name)

    def uses_pool(self) -> bool:
        """Whether the pool's pairs join the loop (asked about, or the label model's
        unlabelled data)."""
        return True

    def needs_posterior(self, config: ALConfig) -> bool:
        """Whether the strategy scores pairs under a posterior (the recipe then fits one)."""
        return False

    def script(self, loop: ALLoop) -> Steps:
        """alg:ALloop: D^0 and theta^0, then per iteration `new_pairs`, labels, a refit; ends
        early when `new_pairs` has nothing to ask (after one more round and refit for the
        pairs withdrawn meanwhile, if any); then the final check (`ALLoop.final_check`), when
        the run has one."""
        iterations = self.config.sizes.iterations
        checked = self.config.sizes.final_check > 0  # its round is the last then
        labeled, pool_ids = yield from loop.start(
            self.uses_pool(), last=iterations == 0 and not checked
        )
        yield from loop.learn(0, labeled)
        for k in range(1, iterations + 1):
            new_ids = yield from self.new_pairs(loop, k, pool_ids)
            ended = new_ids is None
            if ended and not loop.withdrawn_waiting:
                break
            yield from loop.label(new_ids or [], last=(k == iterations or ended) and not checked)
            yield from loop.learn(k, new_ids or [])
            if ended:
                break
        yield from loop.final_check()

    def new_pairs(self, loop: ALLoop, k: int, pool_ids: list[int]) -> Steps:
        """The pair ids to label at iteration k (None: nothing left to ask); may yield the
        simulations it needs first. ``pool_ids``: the pool pairs not asked yet (a strategy
        that asks one removes it)."""
        raise NotImplementedError


def take(pool_ids: list[int], picks: Any) -> list[int]:
    """The pool ids at positions ``picks``, removed from ``pool_ids``."""
    chosen = [pool_ids[int(j)] for j in picks]
    for i in chosen:
        pool_ids.remove(i)
    return chosen
