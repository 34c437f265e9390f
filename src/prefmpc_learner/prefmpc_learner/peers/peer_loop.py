"""The peers' loop: a `Search` proposes a pair of points (log10 weight vectors), the loop runs
and labels the query, the search learns, the loop records its current best.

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

The searches: `peers.glisp` and `peers.prefbo`.

- GLISp (Bemporad & Piga 2021, the ``glis`` package, driven through its incremental
  ``initialize`` / ``update`` interface, which is ask/tell): each query compares GLISp's next
  sample (first) with its current best (second); ``n_initial_random`` = |D^0| (Latin hypercube
  samples before the RBF surrogate acts), ``expected_max_evals`` = budget + 1 (as its
  ``solve`` sets it), the library's defaults otherwise. glis draws from NumPy's global
  generator (pyDOE's lhs, pyswarm's PSO), so every call into it runs with that generator seeded
  from the loop's and the caller's global state restored after. GLISp has no training loss:
  ``loss`` is NaN.
- prefbo: a Laplace pairwise GP (`prefmpc_learner.peers.pref_gp`) on the points in the unit cube,
  refitted after every label with the scales of largest evidence; the first query is a pair of
  uniform points, every later one the EUBO-best pair among the points already run and
  ``prefbo_candidates`` new uniform ones; the best is the run point of largest posterior mean
  (the MAP). ``loss``: the mean negative log-likelihood of the labels at the MAP.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from prefmpc_learner.loop.requests import IterationRecord
from prefmpc_learner.loop.strategies.base import Strategy
from prefmpc_mpc.stability import check_theta
from prefmpc_mpc.theta import Theta

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop, Steps

__all__ = ["PeerStrategy", "Search", "global_numpy_seed"]


@contextlib.contextmanager
def global_numpy_seed(rng: np.random.Generator) -> Iterator[None]:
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


def _candidate(loop: ALLoop, search: Search, index: int, k: int) -> str:
    """The controller id of point ``index`` (registered at its first query ``k``)."""
    cid = f"{loop.name}/p{index}"
    if cid not in loop.controllers:
        w = 10.0 ** search.point(index)
        nx, nu = loop.problem.nx, loop.problem.nu
        loop.controllers[cid] = Theta.diagonal(w[:nx], w[nx : nx + nu], w[nx + nu :])
        loop.versions[cid] = k
    return cid


class PeerStrategy(Strategy):
    """A peer as a strategy: its `search` proposes every query; one history entry per label
    (``n_labels`` = k), the current best simulated on the evaluation states for the record
    and checked for stability, never chosen by them."""

    peer = True
    search: Search
    """The search of the run (made when the run starts)."""

    def withdraw_refusal(self) -> str | None:
        return f"the {self.name} search cannot forget an answer it has learned from"

    def make_search(self, loop: ALLoop) -> Search:
        """The peer's search over the (2 nx + nu)-dimensional log10 weights."""
        raise NotImplementedError

    def script(self, loop: ALLoop) -> Steps:
        problem, search = loop.problem, self.make_search(loop)
        self.search = search
        for k in range(1, self.config.sizes.label_budget + 1):
            first, second = search.propose()
            sid = f"{loop.name}/x{k}"
            loop.states[sid] = loop.rng.uniform(problem.x0_min, problem.x0_max)
            ids = loop.add_pairs(
                [
                    (
                        (_candidate(loop, search, first, k), sid),
                        (_candidate(loop, search, second, k), sid),
                    )
                ]
            )
            yield from loop.simulate(list(loop.pairs[ids[0]]))
            yield from loop.label(ids)
            search.observe(first, second, loop.labels[ids[0]])
            best = _candidate(loop, search, search.best(), k)
            yield from loop.simulate([(best, e) for e in problem.eval_states])
            kappa, umax = loop.evaluate(best)
            theta = loop.controllers[best]
            loop.history.append(
                IterationRecord(
                    iteration=k,
                    n_labels=len(loop.labels),
                    loss=search.loss(),
                    pair_ids=tuple(ids),
                    eval_settling=kappa,
                    eval_max_u=umax,
                    theta=theta,
                    controller_id=best,
                    start="best",
                    candidate_max_settling={"best": int(kappa.max())},
                    fit=search.fit_info(),
                    stability=check_theta(problem, theta, self.config.sizes.horizon).as_dict(),
                )
            )
