"""The ceiling of a taste: the best MPC that a search seeing the taste's exact scores finds.

What no learner has: the taste's exact score of every run. CMA-ES (the ``cma`` package) moves
the log10-weights of the MPC's cost and minimizes the taste's mean score over training states
(never the held-out test states), each candidate's closed loops simulated exactly
(`prefmpc_learner.trajectory.simulate_batch`, the batched exact MPC). Two families of costs:

- "diagonal": Q = diag(10^q) (nx weights), R = diag(10^r) (nu), the paper's C^0 family;
- "per_output": Q = C' diag(10^w) C + floor * mean(10^w) * I (ny output weights and a small
  state floor, so Q > 0 whatever C), R = diag(10^r): a cost about outputs, which may express
  a taste about one output with fewer, better aimed parameters.

Both with the terminal cost P of the DARE of (A, B, Q, R), the MPC's stabilizing terminal. The
search is deterministic under its seed (CMA-ES draws from a numpy Generator of that seed). It
is a ceiling in practice, not in theory: CMA-ES is a local search with a global reach.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.labellers.scored import ScoredTaste
from prefmpc_learner.trajectory import simulate_batch
from prefmpc_mpc.stability import dare_terminal
from prefmpc_mpc.theta import Theta

__all__ = ["PARAMETERIZATIONS", "Ceiling", "ceiling", "mean_score", "theta_of"]

PARAMETERIZATIONS = ("diagonal", "per_output")
STATE_FLOOR = 1e-3
"""The per-output family's state weight, relative to the mean output weight."""
BOUNDS = (-6.0, 6.0)
"""Box of every log10-weight (the C^0 controllers draw theirs from [-2, 2])."""
FAILED = 1e12
"""The score of a candidate whose MPC cannot be built (a DARE without a solution)."""


def n_params(plant: Any, parameterization: str) -> int:
    """How many log10-weights the family has."""
    if parameterization == "diagonal":
        return int(plant.nx) + int(plant.nu)
    if parameterization == "per_output":
        return int(np.shape(plant.C)[0]) + int(plant.nu)
    raise ValueError(
        f"parameterization must be one of {PARAMETERIZATIONS}, got {parameterization!r}"
    )


def theta_of(params: np.ndarray, plant: Any, parameterization: str = "diagonal") -> Theta:
    """The MPC objective of log10-weights ``params`` in a family (module docstring)."""
    nu, nq = int(plant.nu), n_params(plant, parameterization) - int(plant.nu)
    w = 10.0 ** np.asarray(params, dtype=float)
    if w.shape != (nq + nu,):
        raise ValueError(f"{parameterization} needs {nq + nu} log-weights, got {w.shape}")
    if parameterization == "diagonal":
        Q = np.diag(w[:nq])
    else:
        C = np.asarray(plant.C, dtype=float)
        Q = C.T @ np.diag(w[:nq]) @ C + STATE_FLOOR * w[:nq].mean() * np.eye(int(plant.nx))
        Q = 0.5 * (Q + Q.T)
    R = np.diag(w[nq:])
    A, B = np.asarray(plant.A, dtype=float), np.asarray(plant.B, dtype=float)
    return Theta(Q=Q, R=R, P=dare_terminal(A, B, Q, R))


def mean_score(
    taste: ScoredTaste, plant: Any, theta: Theta, x0s: np.ndarray, horizon: int, n_steps: int
) -> float:
    """The taste's mean score of the MPC of ``theta`` over the closed loops from ``x0s``."""
    rollout = simulate_batch(plant, theta, x0s, n_steps, horizon=horizon).rollout
    return float(np.mean(taste.score_arrays(rollout.x, rollout.u)))


@dataclass(frozen=True)
class Ceiling:
    """The outcome of `ceiling`.

    Attributes:
        theta: the best MPC objective found.
        params: its log10-weights.
        train_score: its mean score on the training states.
        history: (evaluations,) the mean training score of every candidate, in order.
        parameterization: the family searched.
        seconds: wall time of the search.
    """

    theta: Theta
    params: np.ndarray
    train_score: float
    history: np.ndarray
    parameterization: str
    seconds: float

    @property
    def evaluations(self) -> int:
        return int(self.history.size)

    def best_so_far(self) -> np.ndarray:
        """(evaluations,) the best training score after each evaluation."""
        return np.minimum.accumulate(self.history)


def ceiling(
    taste: ScoredTaste,
    plant: Any,
    train_x0: np.ndarray,
    *,
    parameterization: str = "diagonal",
    budget: int = 400,
    population: int | None = None,
    seed: int = 0,
    horizon: int = 30,
    n_steps: int = 30,
    start: np.ndarray | None = None,
    sigma0: float = 1.5,
) -> Ceiling:
    """CMA-ES over a family's log10-weights, minimizing the taste's mean score over the
    closed loops from ``train_x0`` (B, nx).

    Args:
        budget: evaluations (each: one MPC, B closed loops of ``n_steps``).
        population: candidates per generation (default CMA-ES's 4 + 3 ln n).
        seed: the seed of CMA-ES's generator; the same seed gives the same search.
        start: the first mean (default all 0: unit weights); ``sigma0``: its step, in decades.
    """
    import cma

    n = n_params(plant, parameterization)
    x0s = np.asarray(train_x0, dtype=float)
    rng = np.random.default_rng(seed)
    options = {
        "bounds": list(BOUNDS),
        "maxfevals": int(budget),
        "seed": np.nan,  # cma seeds nothing global; its draws come from `randn` below
        "randn": lambda *shape: rng.standard_normal(shape),
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        "tolfun": 0.0,
        "tolflatfitness": 10**9,
        "tolfunhist": 0.0,
        "tolx": 0.0,
        "tolstagnation": 10**9,
    }
    if population is not None:
        options["popsize"] = int(population)
    mean0 = np.zeros(n) if start is None else np.asarray(start, dtype=float)
    es = cma.CMAEvolutionStrategy(mean0, sigma0, options)

    def score(params: np.ndarray) -> float:
        try:
            theta = theta_of(params, plant, parameterization)
        except (np.linalg.LinAlgError, ValueError):
            return FAILED
        return mean_score(taste, plant, theta, x0s, horizon, n_steps)

    t0 = time.perf_counter()
    history: list[float] = []
    tried: list[np.ndarray] = []
    while len(history) < budget:
        candidates = es.ask()
        candidates = candidates[: budget - len(history)]
        values = [score(np.asarray(c)) for c in candidates]
        history += values
        tried += [np.asarray(c, dtype=float) for c in candidates]
        if len(candidates) < es.popsize:
            break
        es.tell(candidates, values)
    best = int(np.argmin(history))  # the first minimum
    params = tried[best]
    return Ceiling(
        theta=theta_of(params, plant, parameterization),
        params=params,
        train_score=history[best],
        history=np.asarray(history),
        parameterization=parameterization,
        seconds=time.perf_counter() - t0,
    )


TRAIN_STREAM = 8111
"""Second word of the training states' seed, [seed, TRAIN_STREAM]: a stream no run uses."""


def measure_seed(
    seed: int,
    tastes: Sequence[str],
    parameterizations: Sequence[str],
    *,
    budget: int,
    population: int | None,
    n_train: int,
    n_test: int,
    plant_name: str = "oscillating_masses",
) -> Iterator[tuple[str, dict[str, Any]]]:
    """Every taste's ceilings on one seed against its ten C^0 controllers, all scored on the
    experiment's test states of that seed (`experiment.seed.run_seed` draws the same); one
    (taste, row) at a time."""
    from prefmpc_learner.config.al_config import ALConfig
    from prefmpc_learner.labellers.build import make_labeller
    from prefmpc_learner.labellers.protocol import LabellerContext
    from prefmpc_learner.loop.problem import split_generators
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(plant_name)
    config = ALConfig.flat(seed=int(seed))
    rng = np.random.default_rng(int(seed))
    problem, _ = split_generators(config, plant, rng)
    (g_test,) = rng.spawn(1)
    test_x0 = np.asarray(plant.sample_x0(g_test, n_test), dtype=float)
    train_x0 = np.asarray(
        plant.sample_x0(np.random.default_rng([int(seed), TRAIN_STREAM]), n_train), dtype=float
    )
    c0 = [
        simulate_batch(
            plant, th, test_x0, config.sizes.n_steps, horizon=config.sizes.horizon
        ).rollout
        for th in problem.controllers.values()
    ]
    for name in tastes:
        context = LabellerContext(
            plant, config.sizes.eps, config.sizes.n_steps, np.random.default_rng(0)
        )
        taste = make_labeller(name, context)
        if not isinstance(taste, ScoredTaste):
            raise ValueError(f"labeller {name!r} has no score: no ceiling")
        c0_scores = np.array([taste.score_arrays(r.x, r.u).mean() for r in c0])
        row: dict[str, Any] = {
            "held_out": taste.held_out,
            "c0_best": float(c0_scores.min()),
            "c0_median": float(np.median(c0_scores)),
        }
        for kind in parameterizations:
            found = ceiling(
                taste,
                plant,
                train_x0,
                parameterization=kind,
                budget=budget,
                population=population,
                seed=int(seed),
                horizon=config.sizes.horizon,
                n_steps=config.sizes.n_steps,
            )
            row[kind] = {
                "test": mean_score(
                    taste, plant, found.theta, test_x0, config.sizes.horizon, config.sizes.n_steps
                ),
                "train": found.train_score,
                "evaluations": found.evaluations,
                "train_best_after": {
                    str(k): float(found.best_so_far()[k - 1])
                    for k in (50, 100, 200, 400)
                    if k <= found.evaluations
                },
                "seconds": found.seconds,
                "params": found.params.tolist(),
            }
        yield name, row


def table_markdown(doc: dict[str, Any]) -> str:
    """The ceiling table: per taste and seed, the ceilings' test scores beside the C^0's."""
    kinds = doc["parameterizations"]
    headers = ["taste", "seed", "best C^0", "median C^0"]
    for kind in kinds:
        headers += [f"{kind} ceiling", f"{kind} evals", f"{kind} s"]
    rows = []
    for seed, tastes in doc["seeds"].items():
        for name, row in tastes.items():
            cells = [
                name + (" (held out)" if row["held_out"] else ""),
                seed,
                f"{row['c0_best']:.4g}",
                f"{row['c0_median']:.4g}",
            ]
            for kind in kinds:
                r = row[kind]
                cells += [f"{r['test']:.4g}", str(r["evaluations"]), f"{r['seconds']:.0f}"]
            rows.append(cells)
    from tabulate import tabulate

    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m prefmpc_learner.experiment.ceiling``: the ceiling table (``--help``)."""
    import argparse
    import json
    from pathlib import Path

    from prefmpc_learner.experiment.config import parse_seeds
    from prefmpc_learner.registries import LABELLERS

    tastes = LABELLERS.names(untagged="person")
    parser = argparse.ArgumentParser(
        prog="python -m prefmpc_learner.experiment.ceiling", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-1"))
    parser.add_argument("--tastes", default=",".join(tastes), help="comma list of tastes")
    parser.add_argument("--parameterizations", default=",".join(PARAMETERIZATIONS))
    parser.add_argument("--budget", type=int, default=300, help="evaluations per search")
    parser.add_argument("--population", type=int, default=None)
    parser.add_argument("--train-states", type=int, default=64)
    parser.add_argument("--test-states", type=int, default=200)
    parser.add_argument("--out", type=Path, required=True, help="folder for ceiling.json/.md")
    args = parser.parse_args(argv)
    kinds = [k for k in args.parameterizations.split(",") if k]
    doc: dict[str, Any] = {
        "command": "python -m prefmpc_learner.experiment.ceiling " + " ".join(argv or []),
        "parameterizations": kinds,
        "budget": args.budget,
        "seeds": {},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        rows = measure_seed(
            seed,
            args.tastes.split(","),
            kinds,
            budget=args.budget,
            population=args.population,
            n_train=args.train_states,
            n_test=args.test_states,
        )
        for name, row in rows:  # written as they come: a long measurement keeps what it has
            doc["seeds"].setdefault(str(seed), {})[name] = row
            (args.out / "ceiling.json").write_text(json.dumps(doc, indent=1))
            (args.out / "ceiling.md").write_text(table_markdown(doc))
            print(f"seed {seed} {name} done", flush=True)
    print(table_markdown(doc))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
