"""Expected error reduction (Roy & McCallum 2001) with the log-loss: the pool pair whose label
most lowers the expected entropy of the pool's labels after the refit. On the label model
(`LabelModel.expected_pool_entropy`, its refit one Newton step) when there is one, else on the
cost fit (`expected_pool_entropy` below, the diagonal ridge fit only; prefmpc recipe)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.special import expit

from prefmpc_learner.fit.diagonal_fit import diagonal_columns_of_width
from prefmpc_learner.fit.information import label_entropy
from prefmpc_learner.loop.acquisitions.base import Acquisition, lowest, pairs_of

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["ExpectedErrorReduction", "expected_pool_entropy"]


class ExpectedErrorReduction(Acquisition):
    def target(self, loop: ALLoop) -> np.ndarray | None:
        """The comparisons whose label entropy the score lowers (profile differences; None:
        the unlabelled pool's own)."""
        return None

    def pick(self, loop: ALLoop, pool_ids: list[int], n_k: int) -> np.ndarray:
        model = loop.current
        assert model is not None  # pool scores come after the first fit
        if model.label_model is not None:
            score = model.label_model.expected_pool_entropy(
                loop.profile_differences(pairs_of(loop, pool_ids)), self.target(loop)
            )
            return lowest(score, n_k)
        fT, fS, _ = loop.dataset()
        cT, cS = loop.features(pool_ids)
        score = expected_pool_entropy(fT, fS, cT, cS, model.weights, model.fit["rho"],
                                      loop.problem.nu)  # fmt: skip
        return lowest(score, n_k)


def expected_pool_entropy(
    fT: np.ndarray,
    fS: np.ndarray,
    cT: np.ndarray,
    cS: np.ndarray,
    weights: np.ndarray,
    rho: float,
    nu: int,
) -> np.ndarray:
    """Expected error reduction (Roy & McCallum 2001) with the log-loss, for the diagonal ridge
    fit: for each candidate c, E over y_c ~ expit(z_c) of the candidates' total label entropy
    after adding (c, y_c), the refit taken as one Newton step from the current certified fit on
    its free coordinates (those at the bound d_i = 0 stay there), clipped to d >= 0."""
    cols = diagonal_columns_of_width(fT.shape[1], nu)
    d = weights[cols]
    free = d > 0.0
    Gl = (fS - fT)[:, cols][:, free]
    Gc = (cS - cT)[:, cols]
    n = Gl.shape[0]
    pl = expit(Gl @ d[free])
    H = (Gl.T * (pl * (1.0 - pl))) @ Gl / (n + 1) + 2.0 * rho * np.eye(Gl.shape[1])
    zc = Gc @ d
    pc = expit(zc)
    g = Gc[:, free]
    Hc = H[None] + (pc * (1.0 - pc))[:, None, None] * g[:, :, None] * g[:, None, :] / (n + 1)
    score = np.zeros(Gc.shape[0])
    for yc in (1.0, 0.0):
        grad = (2.0 * rho * d[free][None, :] + (pc - yc)[:, None] * g) / (n + 1)
        step = np.linalg.solve(Hc, -grad[:, :, None])[:, :, 0]
        D = np.zeros((Gc.shape[0], d.size))
        D[:, free] = np.maximum(d[free][None, :] + step, 0.0)
        H_pool = label_entropy(D @ Gc.T).sum(axis=1)  # Z: (refit c, candidate j)
        score += (pc if yc == 1.0 else 1.0 - pc) * H_pool
    return score
