"""``tables.md`` of the experiment: the headline, Tables 1-2 of the paper, paired differences and
the labels needed to reach a target, in Markdown (tables by ``tabulate``).

Every cell is "mean ± h" over seeds, h the 95% confidence half-width t_{0.975,n-1} s/sqrt(n);
with one seed the header says "n=1, no CI" and cells show the value alone; a cell computed
from fewer seeds than the others (a seed without equal settling times) says "(n=k)".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from tabulate import tabulate

from prefmpc_learner.experiment.intervals import LABEL_MARKS, ci95
from prefmpc_learner.experiment.taste_tables import taste_tables

__all__ = ["fmt", "tables_markdown"]


def fmt(stat: dict[str, Any] | None, digits: int = 2, n_all: int | None = None) -> str:
    """One cell from a `prefmpc_learner.experiment.stats.ci95` dict."""
    if stat is None or stat.get("mean") is None:
        return "n/a"
    text = f"{stat['mean']:.{digits}f}"
    if stat.get("ci95") is not None:
        text += f" ± {stat['ci95']:.{digits}f}"
    if n_all is not None and stat["n"] != n_all:
        text += f" (n={stat['n']})"
    return text


def _table(headers: list[str], rows: list[list[Any]]) -> list[str]:
    return [tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True), ""]


def _oracle(meta: dict[str, dict[str, Any]], name: str) -> str:
    """The oracle that answered run ``name`` ("—" for the best C^0, which asks none)."""
    return str(meta[name].get("oracle", "paper")) if name in meta else "—"


def _comparison(
    controllers: dict[str, dict[str, Any]],
    meta: dict[str, dict[str, Any]],
    names: Sequence[str],
    full: str,
    n: int,
) -> list[str]:
    rows = []
    for name in names:
        c = controllers[name]
        eq = fmt(c["equal_settling"], 1, n)
        rows.append(
            [
                name,
                _oracle(meta, name),
                fmt(c["u_learned_avg"], 2, n),
                fmt(c["u_learned_max"], 2, n),
                fmt(c["u_learned_min"], 2, n),
                eq,
                fmt(c["preferred_and_equal"], 1, n),
                fmt(c["preferred_over_full"], 2, n),
                fmt(c["test_mean_settling"], 2, n),
                fmt(c["test_max_settling"], 1, n),
            ]
        )
        f = controllers[full]
        rows.append(
            [
                f"{full} vs {name}",
                _oracle(meta, full),
                fmt(c["u_full_avg"], 2, n),
                fmt(c["u_full_max"], 2, n),
                fmt(c["u_full_min"], 2, n),
                eq,
                "—",
                "—",
                fmt(f["test_mean_settling"], 2, n),
                fmt(f["test_max_settling"], 1, n),
            ]
        )
    headers = ["model", "oracle", "Avg", "Max", "Min", "equal settling", "preferred & equal",
               "preferred over full", "test mean settling", "test max settling"]  # fmt: skip
    return _table(headers, rows)


def _against_labels(doc: dict[str, Any], meta: dict[str, dict[str, Any]], n: int) -> list[str]:
    """Test settling (curve states) at `LABEL_MARKS` labels per run, the best C^0 on the same
    states, and each run's loop wall time per label (from the timing, when present)."""
    summary, n_curve = doc["summary"], doc["config"]["n_curve"]
    loops = [t.get("loop", {}) for t in (doc.get("timing") or {}).get("per_seed_s", {}).values()]
    rows = []
    for name, cells in (summary.get("at_labels") or {}).items():
        labels = summary["controllers"][name]["n_labels"]
        wall = ci95([loop[name] / labels for loop in loops if name in loop])
        rows.append(
            [
                name,
                _oracle(meta, name),
                *(fmt(cells.get(str(m)), 2, n) for m in LABEL_MARKS),
                fmt(wall, 3),
            ]
        )
    best = ci95([float(np.mean(s["best_c0"]["final"]["test"]["settling"][:n_curve]))
                 for s in doc["seeds"].values()])  # fmt: skip
    rows.append(["best C^0", "—", *(fmt(best, 2, n) for _ in LABEL_MARKS), "—"])
    out = [f"## Test settling against labels (the first {n_curve} test states)", "",
           "theta^k of the history entry with exactly that many labels (n/a: none; the AL "
           "runs start at |D^0| labels, the peers at 1). Wall time per label: the run's loop "
           "(its simulations, labels and fits) divided by its labels, in seconds.",
           ""]  # fmt: skip
    headers = ["run", "oracle", *(f"{m} labels" for m in LABEL_MARKS), "wall s / label"]
    return out + _table(headers, rows)


def _labels(ctrl: dict[str, Any]) -> str:
    n = ctrl.get("n_labels")
    return "—" if n is None else str(n)


def _missing(doc: dict[str, Any]) -> list[str]:
    """The section on the loops a sweep misses (none: no section)."""
    missing = doc.get("missing") or []
    if not missing:
        return []
    seeds = sorted({m["seed"] for m in missing})
    done = ", ".join(doc["seeds"]) or "none"
    out = [f"## Incomplete: {len(missing)} loop(s) missing", "",
           f"The loops below did not finish, so seed(s) {', '.join(map(str, seeds))} are left "
           f"out of every table; the tables use the seeds whose loops all finished ({done}). "
           "`prefmpc experiment ... --resume` with the same --out runs the missing loops.",
           ""]  # fmt: skip
    rows = [[m["seed"], m["run"], m["error"]] for m in missing]
    return out + _table(["seed", "loop", "why"], rows)


def tables_markdown(doc: dict[str, Any]) -> str:
    """The whole ``tables.md`` of a results document (of an incomplete sweep: what is missing
    first, then the tables of its complete seeds, if any)."""
    if doc["summary"] is None:
        return "\n".join(["# prefmpc experiment", "", *_missing(doc)])
    cfg = doc["config"]
    al = cfg["al"]
    summary = doc["summary"]
    controllers = summary["controllers"]
    seeds = list(doc["seeds"])
    n = len(seeds)
    n_test = cfg["n_test"]
    meta = next(iter(doc["seeds"].values()))["strategies"]
    runs = [r for r in cfg["runs"] if r in controllers]  # a run its oracle stopped has none
    ci_note = "n=1, no CI" if n == 1 else f"mean ± 95% CI half-width over n={n} seeds"
    out = [
        "# prefmpc experiment",
        "",
        *_missing(doc),
        f"Seeds {seeds[0]}..{seeds[-1]} ({n}); plant {cfg['plant']}; recipes "
        f"{', '.join(cfg['recipes'])}; |C^0| = {al['n_controllers']}, |D^0| = {al['n_initial']}, "
        f"pool {al['n_pool']}, {al['iterations']} AL iterations of {al['n_k']} label(s); MPC "
        f"horizon {al['horizon']}, N = {al['n_steps']} steps, eps = {al['eps']}; acquisition "
        f"{al['acquisition']}, QS state {al['qs_x0']}, label model {al.get('label_model')}, "
        f"policy {al.get('policy')}; {al['n_eval']} evaluation states, "
        f"{n_test} test states; oracles {', '.join(cfg.get('oracles', ['paper']))}; label "
        f"noise: flip {cfg['flip_probs']}, beta {cfg['beta']}.",
        "",
        f"Cells: {ci_note}. Settling times in steps on the {n_test} held-out test states "
        f"(N = {al['n_steps']}: does not settle). unsettled: test trajectories that never "
        f"settle, summed over seeds (of {n_test * n}); unstable: published thetas whose "
        "unconstrained MPC has spectral radius >= 1, summed over seeds.",
        "",
        "## Every controller",
        "",
    ]
    rows = []
    for name in [*runs, "best_c0"]:
        c = controllers[name]
        rows.append([name, _oracle(meta, name), _labels(c), fmt(c["test_mean_settling"], 2, n),
                     fmt(c["test_max_settling"], 1, n), c["test_unsettled_total"],
                     c.get("unstable_thetas_total", "—"), fmt(c["test_mean_max_u"], 3, n),
                     fmt(c["eval_mean_settling"], 2, n)])  # fmt: skip
    out += _table(["controller", "oracle", "labels", "test mean settling", "test max settling",
                   "unsettled", "unstable", "test mean max\\|u\\|", "eval mean settling"],
                  rows)  # fmt: skip
    references = (("random sampling", "paired_vs_random"), ("the best C^0", "paired_vs_best_c0"))
    for title, key in references:
        paired = summary.get(key) or {}
        if not paired:
            continue
        out += [f"## Paired differences against {title} (controller minus it, per seed)", "",
                "Negative = settles faster. A CI entirely below 0 is a difference at the 5% level.",
                ""]  # fmt: skip
        out += _table(
            ["controller", "oracle", "test mean settling", "test max settling"],
            [
                [
                    name,
                    _oracle(meta, name),
                    fmt(p["test_mean_settling"], 2, n),
                    fmt(p["test_max_settling"], 1, n),
                ]
                for name, p in paired.items()
            ],
        )
    targets = summary.get("labels_to_target") or {}
    if targets:
        out += ["## Labels needed to reach a target (test mean settling <= target)", "",
                "Per seed the smallest number of labels at which theta^k reaches the target; "
                "reached: seeds that reach it within the budget; labels: their mean (and CI).",
                ""]  # fmt: skip
        rows = []
        for name, t in targets.items():
            row = [name, _oracle(meta, name)]
            for key in ("best_c0", "full"):
                r = t.get(key)
                row += ["—", "—"] if r is None else [f"{r['reached']}/{r['of']}", fmt(r, 1)]
            rows.append(row)
        out += _table(["run", "oracle", "reached best C^0", "labels", "reached full", "labels"],
                      rows)  # fmt: skip
    out += taste_tables(doc)
    out += _against_labels(doc, meta, n)
    fulls = [r for r in runs if meta[r]["strategy"] == "full"]
    group = lambda r: (meta[r]["recipe"], meta[r]["flip_prob"], meta[r].get("oracle"))  # noqa: E731
    for full in fulls:
        mates = [r for r in runs if group(r) == group(full)]
        pools = [r for r in mates if meta[r]["strategy"] == "pool"]
        qs = [r for r in mates if meta[r]["strategy"] == "qs"]
        others = [r for r in mates if meta[r]["strategy"] == "random"]
        sections = (
            ("Table 1: pool-based AL", pools),
            ("Table 2: query-synthesis AL", qs),
            ("Table 3 (not in the paper): random sampling", others),
        )
        for title, names in sections:
            if names:
                out += [f"## {title} vs {full}", ""]
                out += _comparison(controllers, meta, names, full, n)
    out += [
        "Avg/Max/Min: max_i ||u_i||_inf over the test states where the model and full have the "
        "same settling time, divided by the mean of full's value over all test states. "
        "preferred & equal: of those states, how many prefer the model (the paper's '35 of "
        "these'). Preferred over full: fraction of the test states with Pi_kappa(model, full) "
        "= 1.",
        "",
    ]
    errors = summary.get("errors") or {}
    if errors:
        out += [
            "## Runs stopped by their oracle",
            "",
            "The oracle failed on a query; the run has no numbers above (its answers so far "
            "are in results.json).",
            "",
        ]
        out += _table(
            ["run", "oracle", "seed", "error"],
            [
                [name, _oracle(meta, name), seed, message]
                for name, by_seed in errors.items()
                for seed, message in by_seed.items()
            ],
        )
    return "\n".join(out)
