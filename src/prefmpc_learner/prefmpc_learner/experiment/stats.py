"""Statistics of the experiment: Tables 1-2 against "full", intervals over seeds, paired
differences, curves and the labels each run needs to reach a target.

Documented choices:

- Comparison with "full" on the test states (Tables 1-2), for a controller L:
  ``preferred_over_full`` = fraction of test states with Pi_kappa(T_L, T_full) = 1;
  ``equal_settling`` = number of test states with kappa(T_L) = kappa(T_full) (set S);
  ``preferred_and_equal`` = how many of S prefer L (the paper's "35 of these");
  normalized max|u|: Avg/Max/Min over S of max_i ||u_i||_inf divided by c, the mean of full's
  value over ALL test states. The paper does not define c; its Table 2 gives "full" an Avg of
  1.16 over S, so c is not full's own mean over S, and the mean over every test state is the
  normalizer that fits both of its tables.
- Over seeds: mean and 95% confidence half-width t_{0.975, n-1} s / sqrt(n) (Student t, s the
  sample standard deviation); null for n = 1.
- Paired differences: per seed, controller minus reference (the runs share the seed's
  problem, test states and loop generator), then `ci95`; against "random" and against the best
  C^0, each within the same recipe and noise level.
- Test settling at n labels (`LABEL_MARKS`): per seed, theta^k's mean settling on the first
  ``n_curve`` test states at the history entry with exactly n labels, then `ci95`; a run whose
  history has no such entry (an AL loop below |D^0|, a budget below n) has none.
- Labels to a target: per seed, the smallest number of labels at which theta^k's mean
  settling on the first ``n_curve`` test states is at most the target's on the same states (the
  best C^0, or "full" of the same recipe and noise); a seed where the run never reaches it
  counts as not reached.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from prefmpc_learner.experiment.config import BEST_C0
from prefmpc_learner.experiment.intervals import LABEL_MARKS, ci95
from prefmpc_learner.experiment.taste_stats import summarize_tastes
from prefmpc_learner.labellers.paper import preference_from_scores

__all__ = ["compare_to_full", "summarize"]


def compare_to_full(
    kL: npt.ArrayLike, uL: npt.ArrayLike, kF: npt.ArrayLike, uF: npt.ArrayLike
) -> dict[str, Any]:
    """Tables 1-2 statistics of controller L against "full" on the same test states."""
    kL, kF = np.asarray(kL), np.asarray(kF)
    uL, uF = np.asarray(uL, dtype=float), np.asarray(uF, dtype=float)
    pref = np.atleast_1d(preference_from_scores(kL, uL, kF, uF)).astype(bool)
    equal = kL == kF
    c = float(uF.mean())
    out: dict[str, Any] = {
        "preferred_over_full": float(pref.mean()),
        "equal_settling": int(equal.sum()),
        "preferred_and_equal": int((pref & equal).sum()),
        "u_scale": c if c > 0.0 else None,
        "u_learned": None,
        "u_full": None,
    }
    if equal.any() and c > 0.0:
        for key, u in (("u_learned", uL), ("u_full", uF)):
            r = u[equal] / c
            out[key] = {"avg": float(r.mean()), "max": float(r.max()), "min": float(r.min())}
    return out


def _vs_full(seed_doc: dict[str, Any], name: str, full: str | None) -> dict[str, Any]:
    if name == BEST_C0:
        return (seed_doc["best_c0"].get("vs_full") or {}).get(full) or {}
    return seed_doc["strategies"][name]["final"]["vs_full"] or {}


def _per_seed_numbers(block: dict[str, Any], vs: dict[str, Any]) -> dict[str, Any]:
    """A seed's numbers (float, int or None, as the seed's JSON holds them)."""
    final = block["final"]
    out: dict[str, Any] = {
        "test_mean_settling": final["test"]["mean_settling"],
        "test_max_settling": final["test"]["max_settling"],
        "test_unsettled": final["test"]["unsettled"],
        "test_mean_max_u": final["test"]["mean_max_u"],
        "eval_mean_settling": final["eval"]["mean_settling"],
        "eval_max_settling": final["eval"]["max_settling"],
        "preferred_over_full": vs.get("preferred_over_full"),
        "equal_settling": vs.get("equal_settling"),
        "preferred_and_equal": vs.get("preferred_and_equal"),
        "unstable_thetas": block.get("unstable_thetas"),
    }
    for row in ("u_learned", "u_full"):
        for stat in ("avg", "max", "min"):
            out[f"{row}_{stat}"] = (vs.get(row) or {}).get(stat)
    return out


def _curves(blocks: list[dict[str, Any]]) -> dict[str, Any]:
    n_iter = min(len(b["history"]) for b in blocks)
    out: dict[str, Any] = {
        "iteration": [int(h["iteration"]) for h in blocks[0]["history"][:n_iter]],
        "n_labels": [int(h["n_labels"]) for h in blocks[0]["history"][:n_iter]],
    }
    per_seed = {
        "eval_mean": [[float(np.mean(h["eval_settling"])) for h in b["history"]] for b in blocks],
        "eval_max": [[float(np.max(h["eval_settling"])) for h in b["history"]] for b in blocks],
        "test_mean": [b["test_curve"]["mean_settling"] for b in blocks],
    }
    for key, rows in per_seed.items():
        a = np.array([r[:n_iter] for r in rows], dtype=float)
        out[key] = {
            "mean": a.mean(axis=0).tolist(),
            "min": a.min(axis=0).tolist(),
            "max": a.max(axis=0).tolist(),
            "ci95": [ci95(a[:, j])["ci95"] for j in range(n_iter)],
        }
    return out


def _at_labels(blocks: list[dict[str, Any]]) -> dict[str, Any]:
    """`ci95` over seeds of the test-curve mean settling at each of `LABEL_MARKS` reached."""
    out = {}
    for n in LABEL_MARKS:
        values = [
            dict(
                zip(b["test_curve"]["n_labels"], b["test_curve"]["mean_settling"], strict=True)
            ).get(n)
            for b in blocks
        ]
        if all(v is not None for v in values):
            out[str(n)] = ci95(values)
    return out


def _labels_to(block: dict[str, Any], target: float) -> int | None:
    curve = block["test_curve"]
    for n, value in zip(curve["n_labels"], curve["mean_settling"], strict=True):
        if value <= target + 1e-12:
            return int(n)
    return None


def _reached(values: list[int | None]) -> dict[str, Any]:
    hit = [v for v in values if v is not None]
    return {"reached": len(hit), "of": len(values), **ci95(hit)}


def summarize(doc: dict[str, Any]) -> dict[str, Any]:
    """The "summary" block: per controller `ci95` of every per-seed number; curves; test
    settling at `LABEL_MARKS`; paired differences against "random" and the best C^0; labels
    needed to reach the targets."""
    seeds = list(doc["seeds"].values())
    errors = {n: {seed: s["strategies"][n]["error"] for seed, s in doc["seeds"].items()
                  if "error" in s["strategies"][n]} for n in seeds[0]["strategies"]}  # fmt: skip
    runs = [n for n in seeds[0]["strategies"] if not errors[n]]  # a stopped run: no numbers
    meta = {n: seeds[0]["strategies"][n] for n in runs}
    group = lambda n: (meta[n]["recipe"], meta[n]["flip_prob"], meta[n].get("oracle"))  # noqa: E731
    fulls = {group(n): n for n in runs if meta[n]["strategy"] == "full"}
    first_full = next(iter(fulls.values()), None)

    def block(seed_doc, name):
        return seed_doc[BEST_C0] if name == BEST_C0 else seed_doc["strategies"][name]

    numbers = {
        n: [
            _per_seed_numbers(
                block(s, n), _vs_full(s, n, first_full if n == BEST_C0 else fulls.get(group(n)))
            )
            for s in seeds
        ]
        for n in [*runs, BEST_C0]
    }
    controllers: dict[str, dict[str, Any]] = {
        n: {k: ci95([row[k] for row in rows]) for k in rows[0]} for n, rows in numbers.items()
    }
    for n in runs:
        controllers[n]["n_labels"] = meta[n]["n_labels"]
        controllers[n]["test_unsettled_total"] = int(
            sum(row["test_unsettled"] for row in numbers[n])
        )
        controllers[n]["unstable_thetas_total"] = int(
            sum(row["unstable_thetas"] for row in numbers[n])
        )
    controllers[BEST_C0]["n_labels"] = None
    controllers[BEST_C0]["test_unsettled_total"] = int(
        sum(row["test_unsettled"] for row in numbers[BEST_C0])
    )
    curves = {n: _curves([s["strategies"][n] for s in seeds]) for n in runs}
    at_labels = {n: _at_labels([s["strategies"][n] for s in seeds]) for n in runs}

    def paired(a: str, b: str) -> dict[str, Any]:
        return {
            k: ci95([x[k] - y[k] for x, y in zip(numbers[a], numbers[b], strict=True)])
            for k in ("test_mean_settling", "test_max_settling")
        }

    randoms = {group(n): n for n in runs if meta[n]["strategy"] == "random"}
    vs_random = {
        n: paired(n, randoms[group(n)])
        for n in runs
        if group(n) in randoms and n != randoms[group(n)]
    }
    vs_best = {n: paired(n, BEST_C0) for n in runs}
    targets: dict[str, Any] = {}
    for n in runs:
        if meta[n]["strategy"] == "full":
            continue
        n_curve = doc["config"]["n_curve"]
        best_c0 = [
            float(np.mean(s["best_c0"]["final"]["test"]["settling"][:n_curve])) for s in seeds
        ]
        pairs = zip(seeds, best_c0, strict=True)
        entry = {"best_c0": _reached([_labels_to(block(s, n), t) for s, t in pairs])}
        full = fulls.get(group(n))
        if full is not None:
            full_t = [s["strategies"][full]["test_curve"]["mean_settling"][-1] for s in seeds]
            pairs = zip(seeds, full_t, strict=True)
            entry["full"] = _reached([_labels_to(block(s, n), t) for s, t in pairs])
        targets[n] = entry
    tastes = summarize_tastes(doc)
    return {
        **({"tastes": tastes} if tastes else {}),
        "controllers": controllers,
        "curves": curves,
        "at_labels": at_labels,
        "paired_vs_random": vs_random,
        "paired_vs_best_c0": vs_best,
        "labels_to_target": targets,
        "fallbacks": int(sum(s.get("fallbacks", 0) for s in seeds)),
        # the runs an oracle stopped, by seed (present only when there are some)
        **({"errors": {n: e for n, e in errors.items() if e}} if any(errors.values()) else {}),
    }
