"""GLISp (Bemporad & Piga 2021, the ``glis`` package) as a peer: each query compares GLISp's
next sample (first) with its current best (second); ``n_initial_random`` = |D^0| (Latin
hypercube samples before the RBF surrogate acts), ``expected_max_evals`` = budget + 1 (as its
``solve`` sets it), the library's defaults otherwise. glis draws from NumPy's global generator
(pyDOE's lhs, pyswarm's PSO), so every call into it runs with that generator seeded from the
loop's and the caller's global state restored after. GLISp has no training loss: ``loss`` is
NaN."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.peers.peer_loop import PeerStrategy, global_numpy_seed

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["GLISp", "GLISpSearch"]


class GLISpSearch:
    """GLISp over the log10 weights, one query per GLISp step (next sample vs best)."""

    def __init__(self, dim: int, config: ALConfig, rng: np.random.Generator) -> None:
        # imported here: glis loads numba (LLVM), which no other strategy needs
        from glis.solvers import GLISp

        budget = config.sizes.label_budget
        lo, hi = config.sizes.c0_log10_range
        self.rng = rng
        self.glisp = GLISp(
            bounds=(np.full(dim, float(lo)), np.full(dim, float(hi))),
            n_initial_random=max(2, min(config.sizes.n_initial, budget + 1)),
            expected_max_evals=budget + 1,
            display=0,
        )
        self.started = False

    def propose(self) -> tuple[int, int]:
        if not self.started:
            with global_numpy_seed(self.rng):
                self.glisp.initialize()
            self.started = True
        return int(self.glisp.iter), int(self.glisp.ibest)

    def point(self, index: int) -> np.ndarray:
        return np.asarray(self.glisp.X[index], dtype=float)

    def observe(self, first: int, second: int, label: float) -> None:
        # glis: -1 when the sample (first) is better than the best (second), 1 worse, 0 a tie
        pref = -1 if label > 0.5 else (1 if label < 0.5 else 0)
        with global_numpy_seed(self.rng):
            self.glisp.update(pref)

    def best(self) -> int:
        return int(self.glisp.ibest)

    def loss(self) -> float:
        return math.nan

    def fit_info(self) -> dict[str, Any]:
        return {
            "recipe": "glisp",
            "best_point": int(self.glisp.ibest),
            "rbf_scale": float(self.glisp.theta),
            "active": bool(self.glisp.iter >= self.glisp.n_initial_random),
        }


class GLISp(PeerStrategy):
    name = "glisp"

    def make_search(self, loop: ALLoop) -> GLISpSearch:
        problem = loop.problem
        return GLISpSearch(2 * problem.nx + problem.nu, self.config, loop.rng)
