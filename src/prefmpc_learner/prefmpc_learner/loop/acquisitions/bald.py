"""BALD (Houlsby et al. 2011): the pool pairs whose labels carry the most expected information
about the fit, under the label model's Laplace posterior or the cost fit's bootstrap ensemble
(prefmpc recipe)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.fit.information import bald
from prefmpc_learner.loop.acquisitions.base import Acquisition, pairs_of

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["BALD"]


class BALD(Acquisition):
    needs_posterior = True

    def pick(self, loop: ALLoop, pool_ids: list[int], n_k: int) -> np.ndarray:
        info = bald(loop.logits(pairs_of(loop, pool_ids)))
        return np.argsort(-info, kind="stable")[:n_k]
