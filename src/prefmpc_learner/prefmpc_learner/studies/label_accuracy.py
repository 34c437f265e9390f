"""How well does each model of the answers predict the answers it was not given?

For each seed and label count n: D^0 and the first n - |D^0| pool pairs of a permutation drawn
from its own stream are the labels; the rest of the pool, labelled by the oracle, is held out.
Three models predict P(first preferred) there: the cost fit sigma_theta on the labels
(prefmpc's certified fit, one fit, no label model), the label model
(`prefmpc_learner.fit.label_model`) and its monotone form. With ``--flip`` p each given label is
flipped with probability p (its own stream); the held-out labels stay the oracle's. Scores on
the held-out pairs: the accuracy on those without a tie and the log-loss with ties as y = 0.5;
mean ± 95% CI over the seeds.

``python -m prefmpc_learner.studies.label_accuracy --seeds 100-119 --labels 20,40 [--flip 0.1]
[--oracle paper,input_heavy]`` (any labellers of the registry, one block of rows each)
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from scipy.special import expit
from tabulate import tabulate

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment.config import parse_seeds
from prefmpc_learner.experiment.intervals import ci95
from prefmpc_learner.experiment.tables import fmt
from prefmpc_learner.fit.label_model import fit_label_model, views_of
from prefmpc_learner.fit.prefmpc_fit import cv_folds, fit_prefmpc
from prefmpc_learner.studies.oracle_pool import oracle_pool

__all__ = ["MODELS", "held_out_scores"]

LABEL_MODELS = {
    "label model": "profile",
    "monotone label model": "monotone",
    "components label model": "components",
}
"""The label models compared, by their ``label_model`` setting."""
MODELS = ("cost fit", *LABEL_MODELS)
ORDER_STREAM = 4409
"""Second word of the permutation's seed, [seed, ORDER_STREAM]: a stream no run uses."""


def _scores(p: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    decided = y != 0.5
    accuracy = float(np.mean((p[decided] > 0.5) == (y[decided] > 0.5)))
    q = np.clip(p, 1e-15, 1.0 - 1e-15)
    return accuracy, float(-np.mean(y * np.log(q) + (1.0 - y) * np.log(1.0 - q)))


def held_out_scores(
    seed: int, n_labels: int, config: ALConfig, flip: float = 0.0, oracle: str = "paper"
) -> dict[str, tuple[float, float]]:
    """(accuracy, log-loss) of each of `MODELS` on the held-out pool pairs of ``seed``, every
    pair labelled by ``oracle``."""
    data = oracle_pool(seed, config, n_test=0, oracle=oracle)
    n0 = len(data.problem.initial_pairs)
    if not n0 <= n_labels < len(data.pairs):
        raise ValueError(f"n_labels must be in [|D^0| = {n0}, {len(data.pairs)}): {n_labels}")
    order = np.random.default_rng([int(seed), ORDER_STREAM]).permutation(len(data.pairs) - n0)
    labelled = np.concatenate([np.arange(n0), n0 + order[: n_labels - n0]])
    held = np.setdiff1d(np.arange(len(data.pairs)), labelled)
    y = data.y
    given = y[labelled].copy()
    flipped = np.random.default_rng([int(seed), ORDER_STREAM, 1]).random(given.size) < flip
    given[flipped] = 1.0 - given[flipped]
    cost_config = data.config.replace(label_model="none", policy="fit", bagging=False)
    cost = fit_prefmpc(cost_config.fit, data.f_first[labelled], data.f_second[labelled], given,
                       data.problem.A, data.problem.B, layout=data.layout,
                       rng=np.random.default_rng(0))  # fmt: skip
    z_cost = (data.f_second[held] - data.f_first[held]) @ cost.weights
    scores = {"cost fit": _scores(expit(z_cost), y[held])}
    layout = data.layout
    for name, kind in LABEL_MODELS.items():
        monotone = layout.monotone(layout.blocks) if kind != "profile" else 0
        model = fit_label_model(data.g[labelled], given, data.config.fit.label_lams,
                                cv_folds(labelled.size, data.config.fit.cv_folds),
                                monotone=monotone, views=views_of(layout, kind))  # fmt: skip
        scores[name] = _scores(expit(model.logit(data.g[held])), y[held])
    return scores


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m prefmpc_learner.studies.label_accuracy",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("100-119"))
    parser.add_argument("--labels", default="20,40", help="label counts, comma-separated")
    parser.add_argument("--flip", type=float, default=0.0, help="flip probability of a label")
    parser.add_argument("--oracle", default="paper", help="labellers, comma-separated")
    args = parser.parse_args(argv)
    rows = []
    for oracle in args.oracle.split(","):
        for n in (int(v) for v in args.labels.split(",")):
            per_seed = [held_out_scores(s, n, ALConfig(), args.flip, oracle) for s in args.seeds]
            for name in MODELS:
                acc = ci95(r[name][0] for r in per_seed)
                loss = ci95(r[name][1] for r in per_seed)
                rows.append([oracle, n, name, fmt(acc, 3), fmt(loss, 3)])
    print(tabulate(rows, ["oracle", "labels", "model", "held-out accuracy", "held-out log-loss"],
                   "github", disable_numparse=True))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
