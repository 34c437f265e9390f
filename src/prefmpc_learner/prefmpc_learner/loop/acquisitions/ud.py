"""The paper's pool score a = U x D^k (eq:acquisition), D^k by ``query.diversity``, and U alone
("margin": the pair the fit is least sure of); a batch is picked greedily (`select_pool`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from prefmpc_learner.loop.acquisitions.base import Acquisition, pairs_of
from prefmpc_learner.loop.selection import select_pool

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["Margin", "UncertaintyDiversity"]


class UncertaintyDiversity(Acquisition):
    variant: ClassVar[str | None] = None  # None: the configured D^k

    def pick(self, loop: ALLoop, pool_ids: list[int], n_k: int) -> np.ndarray:
        index, D = loop.pool_geometry()

        def rows(ids: list[int]) -> np.ndarray:
            return np.array([[index[a], index[b]] for a, b in pairs_of(loop, ids)],
                            dtype=int).reshape(-1, 2)  # fmt: skip

        z = loop.logits(pairs_of(loop, pool_ids))
        variant = self.variant or self.config.query.diversity
        return select_pool(z, D, rows(pool_ids), rows(sorted(loop.labels)), n_k, variant)


class Margin(UncertaintyDiversity):
    variant = "1"
