"""The taste sections of ``tables.md`` and the figure of the gap closed against answers: one row
per taste and strategy (prefmpc's runs measured by their own taste, `taste_stats`); a taste held
out of every design decision of the learner is marked "(held out)"."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from tabulate import tabulate

from prefmpc_learner.experiment.taste_measure import gap_closed
from prefmpc_learner.registries import LABELLERS

__all__ = ["plot_gap_vs_answers", "taste_tables"]


def _pct(stat: dict[str, Any] | None) -> str:
    """A gap cell: mean ± CI in percent, the worst seed in brackets."""
    if not stat or stat.get("mean") is None:
        return "n/a"
    text = f"{100 * stat['mean']:.0f}%"
    if stat.get("ci95") is not None:
        text += f" ± {100 * stat['ci95']:.0f}"
    return text + f" [{100 * stat['min']:.0f}%]"


def taste_label(oracle: str) -> str:
    """The oracle's name, marked when it is held out."""
    held = oracle in LABELLERS and "held_out" in LABELLERS.entry(oracle).tags
    return f"{oracle} (held out)" if held else oracle


def _ratio(entry: dict[str, Any] | None) -> str:
    if entry is None or entry["ratio"].get("mean") is None:
        return "—"
    r, d = entry["ratio"], entry["difference"]
    text = f"{r['mean']:.2f}"
    if r.get("ci95") is not None:
        text += f" ± {r['ci95']:.2f}"
    if d.get("ci95") is not None:
        text += f" ({d['mean']:+.1f} ± {d['ci95']:.1f})"
    return text


def taste_tables(doc: dict[str, Any]) -> list[str]:
    """The Markdown of the taste sections (none without a ceiling)."""
    tastes = doc["summary"].get("tastes") or {}
    runs = tastes.get("runs") or {}
    if not runs:
        return []
    marks = sorted({m for r in runs.values() for m in r["gap_at"]}, key=int)
    n = len(doc["config"]["seeds"])
    out = [
        "## Gap closed, by the person's own taste",
        "",
        f"Each run's MPC scored by the taste that answered it, on the held-out test states: "
        f"(best C^0 - run) / (best C^0 - ceiling) of the taste's mean score, mean ± 95% CI "
        f"over {n} seeds, the worst seed in brackets; 0% is the best of the ten random "
        "controllers (chosen on the evaluation states by that taste), 100% the ceiling (CMA-ES "
        "with the taste's exact scores). worse: seeds whose final MPC scores worse than the "
        "best C^0 by that taste.",
        "",
    ]
    rows = []
    for r in runs.values():
        row = [taste_label(r["oracle"]), r["strategy"], f"{r['flip_prob']:g}"]
        row += [_pct(r["gap_at"].get(m)) for m in marks]
        row += [_pct(r["gap_final"]), f"{r['worse_than_best_c0']}/{n}"]
        rows.append(row)
    headers = ["taste", "strategy", "flip", *[f"{m} answers" for m in marks], "final", "worse"]
    out += [tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True), ""]
    out += [
        "## Answers to 50% and 90% of the gap",
        "",
        "Per seed the fewest answers at which theta^k closes the share of the gap on the curve "
        "states; reached: seeds within the budget, median: their median. vs random: the ratio of "
        "the answers to random sampling's, per seed (a seed not reached counts one more than the "
        "budget), mean ± 95% CI, and the paired difference in answers.",
        "",
    ]
    rows = []
    for r in runs.values():
        row = [taste_label(r["oracle"]), r["strategy"], f"{r['flip_prob']:g}"]
        for t in ("0.5", "0.9"):
            a = r["answers_to"][t]
            med = "—" if a["median"] is None else f"{a['median']:.0f}"
            row += [f"{a['reached']}/{a['of']}", med, _ratio(r.get("answers_vs_random", {}).get(t))]
        rows.append(row)
    headers = ["taste", "strategy", "flip", "50%: reached", "median", "vs random",
               "90%: reached", "median", "vs random"]  # fmt: skip
    out += [tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True), ""]
    return out


def plot_gap_vs_answers(doc: dict[str, Any], path: str | Path) -> None:
    """Gap closed on the curve states against answers: a panel per taste, a line per strategy
    (mean over seeds)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    runs = doc["summary"]["tastes"]["runs"]
    seeds = list(doc["seeds"].values())
    oracles = list(dict.fromkeys(r["oracle"] for r in runs.values()))
    cols = min(4, len(oracles))
    rows = int(np.ceil(len(oracles) / cols))
    fig = Figure(figsize=(4.2 * cols, 3.3 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, oracle in zip(axes, oracles, strict=False):
        for name, r in runs.items():
            if r["oracle"] != oracle:
                continue
            curves = []
            for s in seeds:
                run, c0 = s["strategies"][name], s["best_c0"]["tastes"][oracle]
                ceil = s["ceilings"][oracle]
                gaps = [gap_closed(v, c0["curve_mean"], ceil["curve_mean"])
                        for v in run["taste"]["curve"]]  # fmt: skip
                curves.append([np.nan if g is None else g for g in gaps])
            x = seeds[0]["strategies"][name]["test_curve"]["n_labels"]
            label = r["strategy"] + (f" flip {r['flip_prob']:g}" if r["flip_prob"] else "")
            values = np.array(curves, dtype=float)
            seen = np.isfinite(values).any(axis=0)  # a step where no seed has a gap: no point
            mean = np.full(values.shape[1], np.nan)
            mean[seen] = np.nanmean(values[:, seen], axis=0)
            ax.plot(x, 100 * mean, label=label)
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.axhline(90.0, color="grey", lw=0.8, ls=":")
        ax.set_title(taste_label(oracle), fontsize=9)
        ax.set_xlabel("answers")
        ax.set_ylabel("gap closed [%]")
        ax.legend(fontsize=7)
    for ax in axes[len(oracles) :]:
        ax.set_visible(False)
    fig.savefig(path, dpi=110)
