"""The paper's recipe (Section 4): each iteration two Adam + L-BFGS-B fits (`fit_paper`), one
from a random start and one warm started from theta^{k-1}'s parameters, both simulated on the
evaluation states; the one with the smaller MAX settling time is kept, ties to the smaller
mean, then to the warm start. The MPC gets the learned (Q, R, P) as they are. The choice reads
the paper's settling time, an oracle quantity: the paper notes that in practice it means
asking the person about the two MPCs."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.fit.paper_fit import fit_paper
from prefmpc_learner.loop.recipes.base import Recipe

if TYPE_CHECKING:
    from prefmpc_learner.fit.candidate import Candidate
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["PaperRecipe"]


class PaperRecipe(Recipe):
    def candidates(self, loop: ALLoop, k: int, searches: int = 1) -> dict[str, Candidate]:
        fT, fS, y = loop.dataset()
        fit, nu = self.config.fit, loop.problem.nu
        out = {"random": fit_paper(fit, fT, fS, y, nu, warm=None, rng=loop.rng)}
        if loop.current is not None:
            out["warm"] = fit_paper(fit, fT, fS, y, nu, warm=loop.current.params, rng=loop.rng)
        return out

    def choose(self, scores: dict[str, tuple[np.ndarray, np.ndarray]]) -> str:
        ranked = {  # warm first: it wins full ties
            start: (int(kappa.max()), float(kappa.mean()), order)
            for order, (start, (kappa, _)) in enumerate(reversed(scores.items()))
        }
        return min(ranked, key=lambda s: ranked[s])

    def prime(self, loop: ALLoop) -> None:
        """theta^0 of D^0: the warm start of the second fit on every label."""
        loop.current = self.candidates(loop, 0)["random"]
