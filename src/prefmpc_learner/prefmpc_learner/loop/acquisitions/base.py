"""`Acquisition`: a pool score. Built from the run's `ALConfig`; `pick` returns the positions
in the unlabelled pool of the ``n_k`` pairs to ask, best first (ties to the lowest position).
``needs_posterior``: the score reads the logits of a posterior (`ALLoop.logits` then samples
the label model's Laplace posterior, or the recipe fits a bootstrap ensemble)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from prefmpc_learner.config.al_config import ALConfig

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["Acquisition", "lowest", "pairs_of"]


class Acquisition:
    needs_posterior: ClassVar[bool] = False

    def __init__(self, config: ALConfig) -> None:
        self.config = config

    def pick(self, loop: ALLoop, pool_ids: list[int], n_k: int) -> np.ndarray:
        raise NotImplementedError


def pairs_of(loop: ALLoop, ids: list[int]) -> list:
    """The (first, second) trajectory keys of pair ids."""
    return [loop.pairs[i] for i in ids]


def lowest(score: np.ndarray, n_k: int) -> np.ndarray:
    """The positions of the ``n_k`` smallest scores (a stable sort: ties to the first)."""
    return np.argsort(score, kind="stable")[:n_k]
