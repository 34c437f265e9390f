"""An experiment seed's D^0 and pool, every pair simulated and labelled by the oracle: the data
of the studies that look at what the learner could do with the answers (`pool_bound`,
`label_accuracy`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.surrogate import features
from prefmpc_learner.loop.drive import labeller_of
from prefmpc_learner.loop.problem import Problem, TrajKey, split_generators
from prefmpc_learner.trajectory import Trajectory, simulate_batch

__all__ = ["OraclePool", "oracle_pool"]

LABEL_STREAM = 7207
"""The stream of a noisy labeller's answers, beside the seed."""


@dataclass(frozen=True, eq=False)
class OraclePool:
    """D^0 then the pool of one seed: ``y`` the oracle's labels, ``f_first`` / ``f_second``
    the cost fit's features of the first / second runs, ``g`` the label model's profile
    differences (in ``layout``); the seed's ``test_x0`` (as `experiment.seed.run_seed` draws
    them)."""

    plant: Any
    config: ALConfig
    problem: Problem
    pairs: tuple[tuple[TrajKey, TrajKey], ...]
    y: np.ndarray
    f_first: np.ndarray
    f_second: np.ndarray
    g: np.ndarray
    layout: ProfileLayout
    test_x0: np.ndarray


def oracle_pool(
    seed: int,
    config: ALConfig,
    plant_name: str = "oscillating_masses",
    n_test: int = 200,
    oracle: str = "paper",
) -> OraclePool:
    """The `OraclePool` of ``seed`` under ``config`` (its recipe set to prefmpc), labelled by
    the labeller ``oracle`` (a name of the registry or an import path; its random answers, if
    any, from the seed's own stream)."""
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(plant_name)
    al = config.replace(seed=int(seed), recipe="prefmpc")
    rng = np.random.default_rng(int(seed))
    problem, _ = split_generators(al, plant, rng)
    (g_test,) = rng.spawn(1)  # as run_seed draws its test states
    test_x0 = np.asarray(plant.sample_x0(g_test, n_test), dtype=float)
    pairs = (*problem.initial_pairs, *problem.pool_pairs)
    trajs: dict[TrajKey, Trajectory] = {}
    for cid, theta in problem.controllers.items():
        keys = sorted({key for pair in pairs for key in pair if key[0] == cid})
        x0s = np.stack([problem.states[s] for _, s in keys])
        batch = simulate_batch(plant, theta, x0s, al.sizes.n_steps, horizon=al.sizes.horizon)
        trajs.update(zip(keys, batch.trajectories, strict=True))
    labeller = labeller_of(oracle, plant, al, np.random.default_rng([int(seed), LABEL_STREAM]))
    layout = ProfileLayout(al.sizes.n_steps, problem.C.shape[0], problem.nu)
    first = [trajs[a] for a, _ in pairs]
    second = [trajs[b] for _, b in pairs]
    return OraclePool(
        plant=plant,
        config=al,
        problem=problem,
        pairs=pairs,
        y=np.array([float(labeller.compare(a, b)) for a, b in zip(first, second, strict=True)]),
        f_first=features(first),
        f_second=features(second),
        g=layout.of_trajectories(second, problem.C) - layout.of_trajectories(first, problem.C),
        layout=layout,
        test_x0=test_x0,
    )
