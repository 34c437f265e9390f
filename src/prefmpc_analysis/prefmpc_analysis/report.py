"""The report of a learning run from its tables: summary.json's numbers, figures, Markdown.

`summarize` recomputes the run's summary (final metrics, per-iteration history, counts) from the
recording alone; the keys and values match the learner's summary.json where both have them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from tabulate import tabulate

from prefmpc_analysis.tables import Tables

MAX_HEATMAP_ITERATIONS = 6
MAX_QUERY_PLOTS = 6


def _plain(value: Any) -> Any:
    """JSON-ready: numpy scalars to Python, NaN and NA to None."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    if not isinstance(value, str | int | float | bool):
        return None  # pandas' NA
    return value


def summarize(tables: Tables) -> dict[str, Any]:
    """The run's numbers: `metrics` and `history` as in summary.json, counts, what is missing."""
    its, episodes, queries = tables.iterations, tables.episodes, tables.queries
    done = episodes[episodes.complete] if len(episodes) else episodes
    history = [
        {
            "iteration": int(row.iteration),
            "n_labels": int(row.n_labels),
            "loss": row.loss,
            "eval_settling": row.eval_settling,
            "eval_max_u": row.eval_max_u,
            "controller_id": row.controller,
            "theta_version": int(row.theta_version),
        }
        for row in its.itertuples()
    ]
    missing = [
        f"loss of iteration {h['iteration']}: no 'retrained' /learner/status in the bag"
        for h in history
        if math.isnan(h["loss"])
    ]
    labelled = int(queries.label.notna().sum()) if len(queries) else 0
    if history and history[-1]["n_labels"] > labelled:  # e.g. the recorder was down meanwhile
        missing.append(
            f"{history[-1]['n_labels'] - labelled} of the learner's {history[-1]['n_labels']} "
            "labels have no answered Compare call in the bag"
        )
    strategies = tables.statuses.strategy.unique().tolist() or [
        s for s in tables.thetas.strategy.unique() if s != "c0" and ":" not in s
    ]
    summary: dict[str, Any] = {
        "bag": tables.path,
        "truncated": tables.truncated,
        "strategy": strategies[0] if strategies else None,
        "history": history,
        "counts": {
            "episodes": len(done),
            "reruns": int(done.mixed.sum()) if len(done) else 0,
            "ticks": int(tables.ticks.control_time.notna().sum()),
            "labels": labelled,
            "queries": len(queries),
        },
        "theta_versions": int(tables.thetas.version.max()) if len(tables.thetas) else 0,
        "missing": missing,
    }
    if history:
        final = history[-1]
        settling = final["eval_settling"]
        summary["metrics"] = {
            "iteration": final["iteration"],
            "n_labels": final["n_labels"],
            "loss": final["loss"],
            "eval_settling": settling,
            "eval_mean_settling": float(np.mean(settling)) if settling else None,
            "eval_max_settling": int(np.max(settling)) if settling else None,
            "eval_max_u": final["eval_max_u"],
        }
    return _plain(summary)


def _figures(tables: Tables, out: Path) -> list[str]:
    """Write the figures that have data; return their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    t0 = tables.ticks.time.min() if len(tables.ticks) else 0
    its = tables.iterations
    if len(its):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.fill_between(
            its.iteration, its.eval_min_settling, its.eval_max_settling, alpha=0.3, label="min-max"
        )
        ax.plot(its.iteration, its.eval_mean_settling, "o-", label="mean")
        ax.set(xlabel="AL iteration k", ylabel="settling time [steps]")
        ax.set_title("Evaluation settling time per iteration")
        ax.legend()
        names.append(_save(fig, out, "settling.png"))

        shown = its.iloc[np.unique(np.linspace(0, len(its) - 1, MAX_HEATMAP_ITERATIONS).round())]
        kept = tables.thetas.set_index("version")
        fig, axes = plt.subplots(len(shown), 3, figsize=(7, 2.2 * len(shown)), squeeze=False)
        for row_axes, row in zip(axes, shown.itertuples(), strict=True):
            theta = kept.loc[row.theta_version]
            for ax, name in zip(row_axes, "QRP", strict=True):
                image = ax.imshow(theta[name], cmap="viridis")
                fig.colorbar(image, ax=ax, shrink=0.8)
                ax.set_title(f"{name}, k={row.iteration}", fontsize=9)
                ax.set_xticks([])
                ax.set_yticks([])
        names.append(_save(fig, out, "theta.png"))

    answered = tables.queries[tables.queries.answered] if len(tables.queries) else None
    if answered is not None and len(answered):
        fig, ax = plt.subplots(figsize=(6, 3))
        seconds = (answered.answer_time.astype(float) - float(t0)) * 1e-9
        for who, group in answered.assign(seconds=seconds).groupby("answered_by"):
            ax.scatter(group.seconds, group.label.fillna(-0.25), label=who, s=18)
        ax.set_yticks([-0.25, 0, 0.5, 1], ["skipped", "second", "tie", "first"])
        ax.set(xlabel="time [s]", title="Labels")
        ax.legend(fontsize=8)
        names.append(_save(fig, out, "labels.png"))

        chosen = answered.tail(MAX_QUERY_PLOTS)
        fig, axes = plt.subplots(1, len(chosen), figsize=(2.6 * len(chosen), 2.6), squeeze=False)
        for ax, query in zip(axes[0], chosen.itertuples(), strict=True):
            for side, style in (("first", "-"), ("second", "--")):
                norm = np.linalg.norm(getattr(query, f"{side}_x"), axis=1)
                ax.plot(norm, style, label=f"{side} ({getattr(query, f'{side}_controller')})")
            ax.set_title(f"{query.query_id.rsplit('/', 1)[-1]}: label {query.label}", fontsize=8)
            ax.set_xlabel("step")
            ax.legend(fontsize=6)
        axes[0][0].set_ylabel("|x_t|")
        names.append(_save(fig, out, "queries.png"))
    return names


def _save(fig: Any, out: Path, name: str) -> str:
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    fig.clf()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return name


def markdown(summary: dict[str, Any], figures: list[str]) -> str:
    lines = [f"# Learning run: {summary['bag']}", ""]
    if summary["truncated"]:
        lines += ["**Truncated recording** (the writer stopped early): what it holds is below.", ""]
    counts = summary["counts"]
    lines += [
        f"Strategy `{summary['strategy']}`, {summary['theta_versions']} theta versions, "
        f"{counts['episodes']} episodes ({counts['reruns']} reruns), {counts['ticks']} ticks, "
        f"{counts['labels']} labels from {counts['queries']} queries.",
        "",
    ]
    rows = []
    for h in summary["history"]:
        settling = h["eval_settling"]
        loss = "n/a" if h["loss"] is None else f"{h['loss']:.4g}"
        mean = f"{np.mean(settling):.2f}" if settling else "n/a"
        max_ = max(settling, default="n/a")
        rows.append([h["iteration"], h["n_labels"], loss, str(settling), mean, max_])
    headers = ["k", "labels", "loss", "eval settling", "mean", "max"]
    lines.append(tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True))
    lines += ["", *[f"- missing: {m}" for m in summary["missing"]], ""]
    lines += [f"![{name}]({name})" for name in figures]
    return "\n".join(lines) + "\n"


def write_report(tables: Tables, out: Path, figures: bool = True) -> dict[str, Any]:
    """report.json, report.md and the figures into `out`; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(tables)
    names = _figures(tables, out) if figures else []
    (out / "report.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    (out / "report.md").write_text(markdown(summary, names))
    return summary
