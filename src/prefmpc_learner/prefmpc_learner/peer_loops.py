"""The peers as ask/tell loops: GLISp ("glisp") and preference-based BO ("prefbo"), and
`make_loop`, which builds the loop of any strategy name.

Both search the log10 diagonal weights of (Q, R, P) (order q, r, p, as `random_diagonal_theta`
draws C^0) in the box ``ALConfig.c0_log10_range`` per entry, the same box C^0 is drawn from,
and learn no MPC objective: they compare parameter vectors through the closed-loop runs they
produce. Each query k is a pair of candidates run from one new initial state "<name>/x<k>"
drawn uniformly in X0 from the loop's generator (as ``plant.sample_x0`` draws the pool's),
labelled by the driver's preference function like any other pair. After each label the loop
records its current best (history entry k, ``n_labels`` = k): simulated on the evaluation
states for the record, checked for stability, never chosen by them. The budget is every label
the other strategies use, ``n_initial + iterations * n_k``, and every label counts: the peers
have no D^0, so their curves start at 1 label where the AL loops' start at |D^0|.

A candidate j is the controller "<name>/p<j>" with ``theta_version`` the query that first ran
it. Like `ALLoop` (whose ask/tell machinery they reuse), the loops simulate nothing and label
nothing themselves; every random choice comes from the loop's generator.

- GLISp (Bemporad & Piga 2021, the ``glis`` package, driven through its incremental
  ``initialize`` / ``update`` interface, which is ask/tell): each query compares GLISp's next
  sample (first) with its current best (second); ``n_initial_random`` = |D^0| (Latin hypercube
  samples before the RBF surrogate acts), ``expected_max_evals`` = budget + 1 (as its
  ``solve`` sets it), the library's defaults otherwise. glis draws from NumPy's global
  generator (pyDOE's lhs, pyswarm's PSO), so every call into it runs with that generator seeded
  from the loop's and the caller's global state restored after. GLISp has no training loss:
  ``loss`` is NaN.
- prefbo: a Laplace pairwise GP (`prefmpc_learner.pref_gp`) on the points in the unit cube,
  refitted after every label with the scales of largest evidence; the first query is a pair of
  uniform points, every later one the EUBO-best pair among the points already run and
  `N_CANDIDATES` new uniform ones; the best is the run point of largest posterior mean (the
  MAP). ``loss``: the mean negative log-likelihood of the labels at the MAP.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from typing import Any, Protocol

import numpy as np

from prefmpc_learner import pref_gp
from prefmpc_learner.al_loop import ALLoop
from prefmpc_learner.loop_io import IterationRecord, LabelRequest, SimulateRequest
from prefmpc_learner.problem import ALConfig, Problem
from prefmpc_learner.strategies import PEER_STRATEGIES
from prefmpc_mpc.stability import check_theta
from prefmpc_mpc.theta import Theta

__all__ = [
    "N_CANDIDATES",
    "SEARCHES",
    "GLISpSearch",
    "PeerLoop",
    "PrefBOSearch",
    "Search",
    "label_budget",
    "make_loop",
]

N_CANDIDATES = 256
"""New uniform points among which prefbo's EUBO picks, besides the points already run."""


def label_budget(config: ALConfig) -> int:
    """Labels a peer uses: as many as an AL loop's D^0 and iterations together."""
    return config.n_initial + config.iterations * config.n_k


@contextlib.contextmanager
def _global_numpy_seed(rng: np.random.Generator) -> Iterator[None]:
    """NumPy's global generator seeded from ``rng`` for the block, the caller's state after:
    glis's dependencies draw from the global generator and take no Generator."""
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(int(rng.integers(2**32)))  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


class Search(Protocol):
    """What a peer's loop asks of its search over the points (log10 weight vectors)."""

    def propose(self) -> tuple[int, int]:
        """The point indices (first, second) of the next query."""
        ...

    def point(self, index: int) -> np.ndarray:
        """The log10 weights (q, r, p) of a point."""
        ...

    def observe(self, first: int, second: int, label: float) -> None:
        """Take the label of the last query (1: first preferred, 0: second, 0.5: a tie)."""
        ...

    def best(self) -> int:
        """The index of the current best point."""
        ...

    def loss(self) -> float:
        """The training loss of the current fit (NaN if the method has none)."""
        ...

    def fit_info(self) -> dict[str, Any]:
        """JSON-friendly facts of the current fit (``IterationRecord.fit``)."""
        ...


class GLISpSearch:
    """GLISp over the log10 weights, one query per GLISp step (next sample vs best)."""

    def __init__(self, dim: int, config: ALConfig, rng: np.random.Generator) -> None:
        # imported here: glis loads numba (LLVM), which no other strategy needs
        from glis.solvers import GLISp

        budget = label_budget(config)
        lo, hi = config.c0_log10_range
        self.rng = rng
        self.glisp = GLISp(
            bounds=(np.full(dim, float(lo)), np.full(dim, float(hi))),
            n_initial_random=max(2, min(config.n_initial, budget + 1)),
            expected_max_evals=budget + 1,
            display=0,
        )
        self.started = False

    def propose(self) -> tuple[int, int]:
        if not self.started:
            with _global_numpy_seed(self.rng):
                self.glisp.initialize()
            self.started = True
        return int(self.glisp.iter), int(self.glisp.ibest)

    def point(self, index: int) -> np.ndarray:
        return np.asarray(self.glisp.X[index], dtype=float)

    def observe(self, first: int, second: int, label: float) -> None:
        # glis: -1 when the sample (first) is better than the best (second), 1 worse, 0 a tie
        pref = -1 if label > 0.5 else (1 if label < 0.5 else 0)
        with _global_numpy_seed(self.rng):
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


class PrefBOSearch:
    """Preference-based BO: a Laplace pairwise GP and the EUBO acquisition."""

    def __init__(self, dim: int, config: ALConfig, rng: np.random.Generator) -> None:
        lo, hi = config.c0_log10_range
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
        fresh = self.rng.random((N_CANDIDATES, self.dim))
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


SEARCHES: dict[str, Callable[[int, ALConfig, np.random.Generator], Search]] = dict(
    zip(PEER_STRATEGIES, (GLISpSearch, PrefBOSearch), strict=True)
)
"""The search of each peer strategy."""


class PeerLoop(ALLoop):
    """The ask/tell loop of a peer strategy: its `Search` proposes, the loop runs and labels
    the query, the search learns, the loop records the current best."""

    def __init__(
        self,
        problem: Problem,
        strategy: str,
        config: ALConfig,
        rng: np.random.Generator,
        name: str | None = None,
    ) -> None:
        if strategy not in PEER_STRATEGIES:
            raise ValueError(f"unknown peer strategy {strategy!r}; choose from {PEER_STRATEGIES}")
        self.budget = label_budget(config)
        self.search: Search = SEARCHES[strategy](2 * problem.nx + problem.nu, config, rng)
        super().__init__(problem, strategy, config, rng, name)

    def _candidate(self, index: int, k: int) -> str:
        """The controller id of point ``index`` (registered at its first query ``k``)."""
        cid = f"{self.name}/p{index}"
        if cid not in self.controllers:
            w = 10.0 ** self.search.point(index)
            nx, nu = self.problem.nx, self.problem.nu
            self.controllers[cid] = Theta.diagonal(w[:nx], w[nx : nx + nu], w[nx + nu :])
            self._versions[cid] = k
        return cid

    def _script(self) -> Iterator[SimulateRequest | LabelRequest]:
        problem, search = self.problem, self.search
        for k in range(1, self.budget + 1):
            first, second = search.propose()
            sid = f"{self.name}/x{k}"
            self.states[sid] = self._rng.uniform(problem.x0_min, problem.x0_max)
            ids = self._add_pairs(
                [((self._candidate(first, k), sid), (self._candidate(second, k), sid))]
            )
            yield from self._simulate(list(self.pairs[ids[0]]))
            yield from self._label(ids)
            search.observe(first, second, self.labels[ids[0]])
            best = self._candidate(search.best(), k)
            yield from self._simulate([(best, e) for e in problem.eval_states])
            kappa, umax = self._evaluate(best)
            theta = self.controllers[best]
            self.history.append(
                IterationRecord(
                    iteration=k,
                    n_labels=len(self.labels),
                    loss=search.loss(),
                    pair_ids=tuple(ids),
                    eval_settling=kappa,
                    eval_max_u=umax,
                    theta=theta,
                    controller_id=best,
                    start="best",
                    candidate_max_settling={"best": int(kappa.max())},
                    fit=search.fit_info(),
                    stability=check_theta(problem, theta, self.config.horizon).as_dict(),
                )
            )


def make_loop(
    problem: Problem,
    strategy: str,
    config: ALConfig,
    rng: np.random.Generator,
    name: str | None = None,
) -> ALLoop:
    """The loop of ``strategy``: a `PeerLoop` for a peer (`PEER_STRATEGIES`), else `ALLoop`."""
    cls = PeerLoop if strategy in PEER_STRATEGIES else ALLoop
    return cls(problem, strategy, config, rng, name)
