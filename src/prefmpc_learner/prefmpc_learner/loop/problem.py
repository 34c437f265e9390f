"""One AL run's shared data (`Problem`): C^0, D^0, the pool and the evaluation states.

`make_problem` draws C^0, D^0, the pool and the evaluation states of Section 4;
`split_generators` is the one rule every driver (direct, graph, experiment) uses to derive the
problem's generator and one generator per strategy from a seed.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.registries import STRATEGIES
from prefmpc_mpc.theta import Theta

__all__ = [
    "LoopStreams",
    "Problem",
    "TrajKey",
    "make_problem",
    "random_diagonal_theta",
    "split_generators",
]

TrajKey = tuple[str, str]
"""(controller_id, state_id) of a trajectory."""


def random_diagonal_theta(
    nx: int, nu: int, rng: np.random.Generator, log10_range: tuple[float, float] = (-2.0, 2.0)
) -> Theta:
    """Random diagonal (Q, R, P) for C^0: every diagonal entry is 10^U(log10_range), i.i.d.

    Log-uniform over a few decades (default 1e-2..1e2) spreads the closed-loop behaviors from
    sluggish to aggressive, and keeps R > 0 as the MPC needs. Draw order: q, r, p.
    """
    lo, hi = log10_range
    q, r, p = (10.0 ** rng.uniform(lo, hi, size=n) for n in (nx, nu, nx))
    return Theta.diagonal(q, r, p)


@dataclass(frozen=True, eq=False)
class Problem:
    """Data shared by every strategy of one seed: C^0, states, D^0, pool, evaluation states,
    and the plant's matrices (A, B for the stabilizing terminal cost and the check); ``plant``
    is the learner's model of the plant, on which the policy search predicts closed loops."""

    controllers: dict[str, Theta]
    states: dict[str, np.ndarray]
    initial_pairs: tuple[tuple[TrajKey, TrajKey], ...]
    pool_pairs: tuple[tuple[TrajKey, TrajKey], ...]
    eval_states: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    x0_min: np.ndarray
    x0_max: np.ndarray
    nx: int
    nu: int
    plant: Any


def make_problem(config: ALConfig, plant: Any, rng: np.random.Generator) -> Problem:
    """Draw C^0, the D^0 and pool pairs and the evaluation states (Section 4).

    C^0: `random_diagonal_theta` (log-uniform diagonals over ``sizes.c0_log10_range``).
    D^0 then pool: one state uniform in X0 per pair (``plant.sample_x0``) and two distinct
    controllers of C^0 uniformly. Evaluation states: uniform in X0. Four independent child
    generators of ``rng`` (controllers, states, pair controllers, evaluation states), so that
    e.g. a larger pool leaves C^0 and the evaluation states unchanged.
    """
    sizes = config.sizes
    g_ctrl, g_state, g_pair, g_eval = rng.spawn(4)
    controllers = {
        f"c{i}": random_diagonal_theta(plant.nx, plant.nu, g_ctrl, sizes.c0_log10_range)
        for i in range(sizes.n_controllers)
    }
    n_pairs = sizes.n_initial + sizes.n_pool
    x0 = plant.sample_x0(g_state, n_pairs)
    states = {f"x{i}": np.asarray(x0[i], dtype=float) for i in range(n_pairs)}
    pairs = []
    for i in range(n_pairs):
        a, b = g_pair.choice(sizes.n_controllers, size=2, replace=False)
        pairs.append(((f"c{a}", f"x{i}"), (f"c{b}", f"x{i}")))
    xe = plant.sample_x0(g_eval, sizes.n_eval)
    eval_ids = tuple(f"e{i}" for i in range(sizes.n_eval))
    states.update({s: np.asarray(xe[i], dtype=float) for i, s in enumerate(eval_ids)})
    return Problem(
        controllers=controllers,
        states=states,
        initial_pairs=tuple(pairs[: sizes.n_initial]),
        pool_pairs=tuple(pairs[sizes.n_initial :]),
        eval_states=eval_ids,
        A=np.asarray(plant.A, dtype=float),
        B=np.asarray(plant.B, dtype=float),
        C=np.asarray(plant.C, dtype=float),
        x0_min=np.asarray(plant.x0_min, dtype=float),
        x0_max=np.asarray(plant.x0_max, dtype=float),
        nx=int(plant.nx),
        nu=int(plant.nu),
        plant=plant,
    )


class LoopStreams(Mapping[str, np.random.Generator]):
    """The generator of each strategy's loop, children of one generator: a registered
    strategy's is the child at its position in `STRATEGIES` (so earlier strategies keep
    their streams when a name is added at the end); a strategy given by its import path gets
    the child at 2^31 + crc32(path), apart from every registered one. Like a dict, the same
    name gives the same generator object."""

    def __init__(self, parent: np.random.Generator) -> None:
        seq = parent.bit_generator.seed_seq
        if not isinstance(seq, np.random.SeedSequence):
            raise TypeError("the run's generator needs a seed sequence (np.random.default_rng)")
        self._seq = seq
        names = STRATEGIES.names()
        self._gens = {n: np.random.default_rng(c) for n, c in
                      zip(names, seq.spawn(len(names)), strict=True)}  # fmt: skip

    def __getitem__(self, strategy: str) -> np.random.Generator:
        if strategy not in self._gens:
            key = (*self._seq.spawn_key, 2**31 + zlib.crc32(STRATEGIES.check(strategy).encode()))
            child = np.random.SeedSequence(self._seq.entropy, spawn_key=key,
                                           pool_size=self._seq.pool_size)  # fmt: skip
            self._gens[strategy] = np.random.default_rng(child)
        return self._gens[strategy]

    def seed_sequence(self, strategy: str) -> np.random.SeedSequence:
        """The seed sequence of ``strategy``'s stream: a generator made from it afresh starts
        the stream again (the experiment starts every run of a strategy so)."""
        seq = self[strategy].bit_generator.seed_seq
        assert isinstance(seq, np.random.SeedSequence)  # made from a SeedSequence above
        return seq

    def __iter__(self) -> Iterator[str]:
        return iter(self._gens)

    def __len__(self) -> int:
        return len(self._gens)


def split_generators(
    config: ALConfig, plant: Any, rng: np.random.Generator
) -> tuple[Problem, LoopStreams]:
    """The `Problem` of a run and the generator of each strategy's loop (`LoopStreams`).

    Every driver (`run_direct`, the learner node, the experiment) derives its loops this way,
    so the same seed gives the same problem and the same loop whatever drives it.
    """
    g_problem, g_loops = rng.spawn(2)
    return make_problem(config, plant, g_problem), LoopStreams(g_loops)
