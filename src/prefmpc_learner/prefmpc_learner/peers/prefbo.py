"""Preference-based Bayesian optimization as a peer: a Laplace pairwise GP (`peers.pref_gp`) on
the points in the unit cube, refitted after every label with the scales of largest evidence;
the first query is a pair of uniform points, every later one the EUBO-best pair among the
points already run and ``peers.prefbo_candidates`` new uniform ones; the best is the run point
of largest posterior mean (the MAP). ``loss``: the mean negative log-likelihood of the labels
at the MAP."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.peers import pref_gp
from prefmpc_learner.peers.peer_loop import PeerStrategy

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["PrefBOSearch", "PreferenceBO"]


class PrefBOSearch:
    """Preference-based BO: a Laplace pairwise GP and the EUBO acquisition."""

    def __init__(self, dim: int, config: ALConfig, rng: np.random.Generator) -> None:
        lo, hi = config.sizes.c0_log10_range
        self.n_candidates = config.peers.prefbo_candidates
        self.lower, self.upper = float(lo), float(hi)
        self.dim = dim
        self.rng = rng
        self.unit: list[np.ndarray] = []  # the points run so far, in [0, 1]^dim
        self.comparisons: list[tuple[int, int, float]] = []
        self.gp: pref_gp.PairwiseGP | None = None

    def _add(self, u: np.ndarray) -> int:
        self.unit.append(np.asarray(u, dtype=float))
        return len(self.unit) - 1

    def propose(self) -> tuple[int, int]:
        if self.gp is None:
            return self._add(self.rng.random(self.dim)), self._add(self.rng.random(self.dim))
        n = len(self.unit)
        fresh = self.rng.random((self.n_candidates, self.dim))
        candidates = np.concatenate([np.stack(self.unit), fresh])
        i, j = pref_gp.eubo_pair(self.gp, candidates)
        first = i if i < n else self._add(candidates[i])
        second = j if j < n else self._add(candidates[j])
        return first, second

    def point(self, index: int) -> np.ndarray:
        return self.lower + self.unit[index] * (self.upper - self.lower)

    def observe(self, first: int, second: int, label: float) -> None:
        self.comparisons.append((first, second, float(label)))
        pairs = np.array([c[:2] for c in self.comparisons], dtype=int)
        y = np.array([c[2] for c in self.comparisons])
        self.gp = pref_gp.fit(np.stack(self.unit), pairs, y)

    def _fitted(self) -> pref_gp.PairwiseGP:
        if self.gp is None:
            raise RuntimeError("prefbo has no fit before its first label")
        return self.gp

    def best(self) -> int:
        return int(np.argmax(np.asarray(self._fitted().f)[: len(self.unit)]))

    def loss(self) -> float:
        return -float(self._fitted().loglik) / len(self.comparisons)

    def fit_info(self) -> dict[str, Any]:
        gp = self._fitted()
        return {
            "recipe": "prefbo",
            "lengthscale": float(gp.lengthscale),
            "outputscale": float(gp.outputscale),
            "log_evidence": float(gp.log_evidence),
            "newton_iterations": int(gp.iterations),
            "newton_step": float(gp.step),
            "points": len(self.unit),
        }


class PreferenceBO(PeerStrategy):
    name = "prefbo"

    def make_search(self, loop: ALLoop) -> PrefBOSearch:
        problem = loop.problem
        return PrefBOSearch(2 * problem.nx + problem.nu, self.config, loop.rng)
