"""How much better than random sampling could any pool score be? A greedy oracle bound.

Pool AL adds ``iterations`` pairs from the pool to D^0 by a label-only score. This adds them by
what no learner has: at each step, the pool pair that gives the prefmpc recipe's MPC with the
lowest mean settling time on ``n_select`` states drawn apart from the evaluation and test
states. ``labels="known"`` scores a pair with its oracle label (a chooser that knows the answer
before it asks); ``labels="worst"`` with the worse of its two possible labels (one that knows
the performance of every outcome but not the answer, as a pool score does not);
``labels="expected"`` with the mean of the two weighted by the learner's probability of each
label (a Bayesian chooser whose belief about the answer is the learner's: the label model's,
or without one the cost fit's bootstrap ensemble mean, better calibrated than its point fit).
The learner is the configured prefmpc recipe's distilled fit (the policy search,
`policy_search`, is not applied: each step scores every candidate by refits, and the bounds
were measured before the search existed); the pool pairs not chosen are its unlabelled pairs,
as in a pool run.
The final MPC
is scored on the experiment's test states of the same seed, so ``experiment_compare`` pairs it
with an experiment's runs. Greedy choice is not optimal, so this bounds what a pool score can
reach in practice, not in theory.

``python -m prefmpc_learner.studies.pool_bound --seeds 0-19 --jobs 2 --out DIR [--labels worst]
[--candidates N] [--label-model none]`` writes ``DIR/results.json`` with the run
``prefmpc/pool-oracle``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import expit

from prefmpc_learner.config.al_config import LABEL_MODELS, ALConfig, SizesConfig
from prefmpc_learner.experiment.config import parse_seeds
from prefmpc_learner.experiment.evaluation import Scorer, metrics_block
from prefmpc_learner.fit.candidate import Candidate
from prefmpc_learner.fit.prefmpc_fit import fit_prefmpc
from prefmpc_learner.studies.oracle_pool import oracle_pool
from prefmpc_learner.studies.oracle_study import run_study

__all__ = ["LABELS", "RUN", "greedy_pool_bound"]

RUN = "prefmpc/pool-oracle"
LABELS = ("known", "worst", "expected")
SELECT_STREAM = 7919
"""Second word of the selection states' seed, [seed, SELECT_STREAM]: a stream no run uses."""


def greedy_pool_bound(
    seed: int,
    config: ALConfig | None = None,
    *,
    plant_name: str = "oscillating_masses",
    n_test: int = 200,
    n_select: int = 30,
    labels: str = "known",
    candidates: int | None = None,
) -> dict[str, Any]:
    """The greedy oracle's picks and its final MPC's test settling for one seed (the problem,
    D^0, pool and test states of `experiment_seed.run_seed` for the same seed and sizes).
    ``candidates``: score only that many remaining pairs per step, drawn from a stream of their
    own (all of them by default)."""
    if labels not in LABELS:
        raise ValueError(f"labels must be one of {LABELS}")
    data = oracle_pool(seed, config or ALConfig(), plant_name, n_test)
    plant, al, problem, pairs = data.plant, data.config, data.problem, data.pairs
    y, fT, fS, g, test_x0 = data.y, data.f_first, data.f_second, data.g, data.test_x0
    select_rng = np.random.default_rng([int(seed), SELECT_STREAM])
    select_x0 = np.asarray(plant.sample_x0(select_rng, n_select), dtype=float)

    def fit_on(ids: list[int], given: np.ndarray, step: int, posterior: bool = False) -> Candidate:
        """The recipe's fit on pairs ``ids`` labelled ``given``, the rest of the pool as its
        unlabelled pairs (as `ALLoop` fits a pool run)."""
        rest = np.setdiff1d(np.arange(len(pairs)), ids)
        unlabelled = (fT[rest], fS[rest], g[rest]) if rest.size else None
        return fit_prefmpc(al.fit, fT[ids], fS[ids], given, problem.A, problem.B,
                           layout=data.layout, rng=np.random.default_rng([int(seed), step]),
                           posterior=posterior, profiles=g[ids],
                           unlabelled=unlabelled)  # fmt: skip

    score = Scorer(plant, al.sizes.horizon, al.sizes.n_steps, problem.C, al.sizes.eps)

    def settling(
        ids: list[int], step: int, x0s: np.ndarray, last: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Settling and max |u| on x0s of the MPC fitted to pairs ``ids`` (the last one
        labelled ``last`` instead of its oracle label when given)."""
        given = y[ids].copy()
        if last is not None:
            given[-1] = last
        return score(fit_on(ids, given, step).theta, x0s)

    chosen = list(range(len(problem.initial_pairs)))
    remaining = list(range(len(chosen), len(pairs)))
    select_curve = []
    pick_rng = np.random.default_rng([int(seed), SELECT_STREAM, 1])
    outcomes = (None,) if labels == "known" else (0.0, 1.0)
    for step in range(al.sizes.iterations * al.sizes.n_k):
        scored = remaining
        if candidates is not None and candidates < len(remaining):
            scored = sorted(pick_rng.choice(remaining, size=candidates, replace=False).tolist())
        outcome = {c: [float(settling([*chosen, c], step, select_x0, v)[0].mean())
                       for v in outcomes] for c in scored}  # fmt: skip
        if labels == "expected":  # P(first preferred) under the learner's belief
            fit = fit_on(chosen, y[chosen], step, posterior=al.fit.label_model == "none")
            if fit.label_model is not None:  # the label model
                p1 = expit(fit.label_model.logit(g[scored]))
            else:  # the cost fit's bootstrap ensemble's mean
                assert fit.ensemble is not None
                p1 = expit(fit.ensemble @ (fS[scored] - fT[scored]).T).mean(axis=0)
            scores = [p1[j] * outcome[c][1] + (1.0 - p1[j]) * outcome[c][0]
                      for j, c in enumerate(scored)]  # fmt: skip
        else:
            scores = [max(outcome[c]) for c in scored]
        best = int(np.argmin(scores))  # ties: the first in pool order
        chosen.append(scored[best])
        remaining.remove(scored[best])
        select_curve.append(scores[best])
    test = metrics_block(
        *settling(chosen, al.sizes.iterations * al.sizes.n_k, test_x0), al.sizes.n_steps
    )
    n0 = len(problem.initial_pairs)
    return {
        "chosen_pool_pairs": [i - n0 for i in chosen[n0:]],
        "select_curve": select_curve,
        "final": {"test": test},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m prefmpc_learner.studies.pool_bound",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-19"))
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--n-select", type=int, default=30)
    parser.add_argument("--iterations", type=int, default=SizesConfig.iterations)
    parser.add_argument("--pool-size", type=int, default=SizesConfig.n_pool)
    parser.add_argument("--labels", choices=LABELS, default="known")
    parser.add_argument("--candidates", type=int, default=None)
    parser.add_argument("--label-model", choices=LABEL_MODELS, default="profile")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    config = ALConfig.flat(iterations=args.iterations, n_pool=args.pool_size,
                      label_model=args.label_model, policy="fit")  # fmt: skip
    options = {"plant_name": "oscillating_masses", "n_test": 200, "n_select": args.n_select,
               "labels": args.labels, "candidates": args.candidates}  # fmt: skip
    run_study(greedy_pool_bound, RUN, args.seeds, config, options, args.jobs, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
