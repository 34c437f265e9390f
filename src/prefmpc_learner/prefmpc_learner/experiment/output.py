"""The experiment's files: ``results.json`` (exact text), ``tables.md`` and the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefmpc_learner.jsonio import dumps, write_whole

__all__ = ["write_outputs"]


def write_outputs(doc: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Write ``results.json``, ``tables.md``, ``fig1_settling.png`` (random, pool, qs of every
    recipe), ``fig2_diversity.png`` (with pool variants), ``fig3_labels.png`` (test settling
    against labels per noise level, the peers too); a figure only when it has runs to show (an
    experiment of "full" alone has no curve; an incomplete one with no complete seed has no
    figure). Returns the paths by kind."""
    from prefmpc_learner.experiment.figures import plot_curves, plot_test_vs_labels
    from prefmpc_learner.experiment.tables import tables_markdown

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"results": out / "results.json", "tables": out / "tables.md"}
    write_whole(paths["results"], dumps(doc))
    write_whole(paths["tables"], tables_markdown(doc))
    summary = doc["summary"]
    if summary is None:  # no seed finished all its loops: nothing to plot
        return paths
    runs = [n for n in doc["config"]["runs"] if n in summary["curves"]]  # not a stopped run
    meta = next(iter(doc["seeds"].values()))["strategies"]
    clean = [n for n in runs if meta[n]["flip_prob"] == 0.0]
    fulls = {n: n for n in clean if meta[n]["strategy"] == "full"}
    refs = {**fulls, "best C^0": "best_c0"}
    # per AL iteration: the recipes' runs only (a peer's iteration is a label, from 1)
    main = [
        n for n in clean if meta[n]["strategy"] != "full" and "[" not in n and meta[n]["recipe"]
    ]
    if main:
        paths["fig1"] = out / "fig1_settling.png"
        plot_curves(summary, main, paths["fig1"], "Settling time on the evaluation states per "
                    "AL iteration (Fig. 1)", refs)  # fmt: skip
    pools = [n for n in clean if meta[n]["strategy"] == "pool"]
    if len(pools) > len(doc["config"]["recipes"]):
        paths["fig2"] = out / "fig2_diversity.png"
        plot_curves(summary, pools, paths["fig2"], "Pool-based AL: diversity variants D^k "
                    "(Fig. 2)", refs)  # fmt: skip
    panels: dict[str, list[str]] = {}
    for n in runs:
        if meta[n]["strategy"] != "full" and "[" not in n:
            panels.setdefault(f"{meta[n]['flip_prob']:.0%} flipped labels", []).append(n)
    if panels:
        best = summary["controllers"]["best_c0"]["test_mean_settling"]["mean"]
        paths["fig3"] = out / "fig3_labels.png"
        plot_test_vs_labels(summary, panels, paths["fig3"], {"best C^0": best} if best else None)
    if doc["summary"].get("tastes", {}).get("runs"):
        from prefmpc_learner.experiment.taste_tables import plot_gap_vs_answers

        paths["fig4"] = out / "fig4_gap_vs_answers.png"
        plot_gap_vs_answers(doc, paths["fig4"])
    return paths
