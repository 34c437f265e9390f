"""Statistics of the runs measured by their own taste (`taste_measure`): the gap closed at every
label mark with 95% intervals over seeds and the worst seed, the seeds on which the learned
MPC is worse than the best C^0, and the answers needed to close 50% and 90% of the gap,
paired against random sampling.

Documented choices:

- Gap closed of a run on a seed: (best C^0 - run) / (best C^0 - ceiling) of the taste's mean
  scores on that seed's test states (`taste_measure.gap_closed`); a seed whose ceiling is no
  better than its best C^0 has no gap and is left out of that cell (its count says so).
- Worse than the best C^0: the final MPC's mean score above the best C^0's on the test states
  (by that taste): the case the product must never produce.
- Answers to a target t (0.5, 0.9): per seed, the fewest labels at which theta^k's gap closed
  on the curve states (the test states' first ``n_curve``) is at least t; a seed that never
  gets there within the budget is "not reached" and counts, in the ratio to random sampling,
  as one label more than the budget (a lower bound of what it needs).
- The ratio to random: per seed, the run's answers over random sampling's (same recipe,
  oracle and noise), then `stats.ci95`; below 1 the run needs fewer answers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.experiment.intervals import LABEL_MARKS, ci95
from prefmpc_learner.experiment.taste_measure import gap_closed

__all__ = ["TARGETS", "summarize_tastes"]

TARGETS = (0.5, 0.9)
"""Shares of the gap whose answers-to-reach are counted."""


def _answers_to(n_labels: list[int], gaps: list[float | None], target: float) -> int | None:
    for n, g in zip(n_labels, gaps, strict=True):
        if g is not None and g >= target:
            return int(n)
    return None


def summarize_tastes(doc: dict[str, Any]) -> dict[str, Any]:
    """The "tastes" block of the summary: per run measured by a taste with a ceiling, the gap
    closed at the marks and at the end, the seeds worse than the best C^0, the answers to the
    `TARGETS`, and the paired ratio of those answers to random sampling's."""
    seeds = list(doc["seeds"].values())
    if not seeds or "ceilings" not in seeds[0]:
        return {}
    meta = seeds[0]["strategies"]
    runs = [n for n, m in meta.items() if "taste" in m and m["oracle"] in seeds[0]["ceilings"]]
    per_run: dict[str, dict[str, Any]] = {}
    answers: dict[str, dict[float, list[int | None]]] = {}
    for name in runs:
        oracle = meta[name]["oracle"]
        marks: dict[str, list[float | None]] = {}
        final, worse, margin = [], 0, []
        to_target: dict[float, list[int | None]] = {t: [] for t in TARGETS}
        budget = 0
        for s in seeds:
            run, c0 = s["strategies"][name], s["best_c0"]["tastes"][oracle]
            ceil = s["ceilings"][oracle]
            taste = run["taste"]
            for mark, score in taste["marks"].items():
                marks.setdefault(mark, []).append(gap_closed(score, c0["test_mean"],
                                                             ceil["test_mean"]))  # fmt: skip
            final.append(gap_closed(taste["final_test"], c0["test_mean"], ceil["test_mean"]))
            worse += int(taste["final_test"] > c0["test_mean"])
            margin.append(taste["final_test"] / c0["test_mean"] if c0["test_mean"] else None)
            n_labels = run["test_curve"]["n_labels"]
            budget = max(budget, n_labels[-1])
            gaps = [gap_closed(v, c0["curve_mean"], ceil["curve_mean"]) for v in taste["curve"]]
            for t in TARGETS:
                to_target[t].append(_answers_to(n_labels, gaps, t))
        answers[name] = to_target
        per_run[name] = {
            "oracle": oracle,
            "strategy": meta[name]["strategy"],
            "recipe": meta[name]["recipe"],
            "flip_prob": meta[name]["flip_prob"],
            "gap_at": {m: ci95(v) for m, v in sorted(marks.items(), key=lambda kv: int(kv[0]))},
            "gap_final": ci95(final),
            "worse_than_best_c0": worse,
            "score_over_best_c0": ci95(margin),
            "answers_to": {
                f"{t:g}": {
                    "reached": sum(v is not None for v in vals),
                    "of": len(vals),
                    "median": float(np.median([v for v in vals if v is not None]))
                    if any(v is not None for v in vals)
                    else None,
                }
                for t, vals in to_target.items()
            },
            "budget": budget,
        }
    group = lambda n: (meta[n]["recipe"], meta[n]["flip_prob"], meta[n]["oracle"])  # noqa: E731
    randoms = {group(n): n for n in runs if meta[n]["strategy"] == "random"}
    for name in runs:
        ref = randoms.get(group(name))
        if ref is None or ref == name:
            continue
        ratios: dict[str, Any] = {}
        for t in TARGETS:
            cap = per_run[name]["budget"] + 1
            mine = [cap if v is None else v for v in answers[name][t]]
            theirs = [cap if v is None else v for v in answers[ref][t]]
            ratios[f"{t:g}"] = {
                "ratio": ci95([a / b for a, b in zip(mine, theirs, strict=True)]),
                "difference": ci95([a - b for a, b in zip(mine, theirs, strict=True)]),
            }
        per_run[name]["answers_vs_random"] = ratios
    return {"marks": [str(m) for m in LABEL_MARKS], "targets": list(TARGETS), "runs": per_run}
