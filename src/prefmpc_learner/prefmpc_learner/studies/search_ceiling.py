"""How good could the policy search's MPC get if it knew the oracle? Its ceiling on a seed.

The policy search (`policy_search`) moves the fitted theta within a family (Q and R scaled by
congruence, log-scales within ``radius``) by the label model's utility of runs. This runs the
same cross-entropy method on what no learner has: the oracle's exact mean settling time of the
MPC (its own box QPs) from ``n_select`` states drawn apart from the evaluation and test states,
from the recipe's distilled fit on D^0 (the theta every strategy starts from). Its MPC on the
experiment's test states of the seed is what better answers, better pairs or a better label
model could at most buy within that family, so ``experiment_compare`` against an experiment's
runs gives the headroom left to any acquisition strategy. The cross-entropy method is not a
global optimizer: this is a ceiling in practice, not in theory.

``python -m prefmpc_learner.studies.search_ceiling --seeds 0-19 --jobs 2 --out DIR [--rounds R]
[--population N]`` writes ``DIR/results.json`` with the run ``prefmpc/search-oracle``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig, SearchConfig
from prefmpc_learner.experiment.config import parse_seeds
from prefmpc_learner.experiment.evaluation import Scorer, metrics_block
from prefmpc_learner.fit.policy_search import SearchSettings, cross_entropy, scaled_theta
from prefmpc_learner.fit.prefmpc_fit import fit_prefmpc
from prefmpc_learner.studies.oracle_pool import oracle_pool
from prefmpc_learner.studies.oracle_study import run_study
from prefmpc_mpc.theta import Theta

__all__ = ["RUN", "search_ceiling"]

RUN = "prefmpc/search-oracle"
SELECT_STREAM = 7927
"""Second word of the selection states' seed, [seed, SELECT_STREAM]: a stream no run uses."""


def search_ceiling(
    seed: int,
    config: ALConfig | None = None,
    *,
    plant_name: str = "oscillating_masses",
    n_test: int = 200,
    n_select: int = 64,
) -> dict[str, Any]:
    """The oracle-guided search's MPC for one seed (the problem, D^0 and test states of
    `experiment_seed.run_seed` for the same seed and sizes), scored on the test states, with
    its start's score; ``config``'s search_rounds, search_population and search_radius set
    the search."""
    data = oracle_pool(seed, config or ALConfig(), plant_name, n_test)
    plant, al, problem = data.plant, data.config, data.problem
    n0 = len(problem.initial_pairs)
    start = fit_prefmpc(al.fit, data.f_first[:n0], data.f_second[:n0], data.y[:n0], problem.A,
                        problem.B, layout=data.layout,
                        rng=np.random.default_rng([int(seed), SELECT_STREAM, 1]),
                        profiles=data.g[:n0],
                        unlabelled=(data.f_first[n0:], data.f_second[n0:], data.g[n0:]),
                        ).theta  # fmt: skip
    select_x0 = np.asarray(
        plant.sample_x0(np.random.default_rng([int(seed), SELECT_STREAM]), n_select), dtype=float
    )
    settings = SearchSettings.of(al)

    scorer = Scorer(plant, al.sizes.horizon, al.sizes.n_steps, problem.C, al.sizes.eps)

    def score(a: np.ndarray) -> np.ndarray:
        thetas = [scaled_theta(start, row, plant, al.fit.terminal) for row in a]
        return np.array([-scorer(th, select_x0)[0].mean() for th in thetas])

    rng = np.random.default_rng([int(seed), SELECT_STREAM, 2])
    a_all, u_all = cross_entropy(score, start.Q.shape[0] + start.R.shape[0], settings, rng)
    best = int(np.argmax(u_all))  # the first maximum: the start on ties
    theta = start if best == 0 else scaled_theta(start, a_all[best], plant, al.fit.terminal)

    def test_of(th: Theta) -> dict[str, Any]:
        return metrics_block(*scorer(th, data.test_x0), al.sizes.n_steps)

    return {
        "select_mean_settling": float(-u_all[best]),
        "candidates": int(a_all.shape[0]),
        "start": {"test": test_of(start)},
        "final": {"test": test_of(theta)},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m prefmpc_learner.studies.search_ceiling",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-19"))
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--n-select", type=int, default=64)
    parser.add_argument("--rounds", type=int, default=16)
    parser.add_argument("--population", type=int, default=32)
    parser.add_argument("--radius", type=float, default=SearchConfig.search_radius)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    config = ALConfig.flat(policy="fit").replace(search_rounds=args.rounds,
                     search_population=args.population, search_radius=args.radius)  # fmt: skip
    options = {"plant_name": "oscillating_masses", "n_test": 200, "n_select": args.n_select}
    run_study(search_ceiling, RUN, args.seeds, config, options, args.jobs, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
