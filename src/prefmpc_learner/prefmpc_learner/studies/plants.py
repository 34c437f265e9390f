"""Per plant: the learned MPC against the best and the median C^0 controller on the held-out test
states, paired by seed, with 95% intervals (docs/plants.md, "Measured").

An experiment's results.json holds the learned runs and the best C^0 (picked on the evaluation
states), not the median C^0: this study rebuilds each seed's C^0 and test states exactly as
`prefmpc_learner.experiment.seed.run_seed` does (the same generators) and scores every C^0
member on the test states. The median C^0 of a seed is the median over its members of their
test mean settling: what an untuned controller gives, typically.

Under a taste of the suite (an experiment with ``--oracle NAME``), `taste_table` compares the
same three by the taste's own mean score on the test states (lower is better), which
results.json holds for every C^0 member already.

``python -m prefmpc_learner.studies.plants DIR [DIR ...] [--run prefmpc/pool] [--oracle NAME]
[--markdown]`` prints one JSON table per experiment folder DIR (and per ``--oracle``, given once
per taste), or with ``--markdown`` the taste tables as the rows of docs/plants.md's table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tabulate import tabulate

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment.evaluation import Scorer
from prefmpc_learner.experiment.stats import ci95
from prefmpc_learner.loop.problem import split_generators
from prefmpc_plant.model import plant_by_name

__all__ = ["c0_test_means", "plant_table", "taste_table"]


def c0_test_means(doc: dict[str, Any], seed: int) -> list[float]:
    """The test mean settling of every C^0 member of ``seed`` in the experiment ``doc``."""
    cfg = doc["config"]
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg["al"].items()}
    al = ALConfig.flat(**values, seed=int(seed), strategies=("pool",), recipe="prefmpc")
    plant = plant_by_name(cfg["plant"])
    rng = np.random.default_rng(int(seed))
    problem, _ = split_generators(al, plant, rng)
    (g_test,) = rng.spawn(1)
    test_x0 = np.asarray(plant.sample_x0(g_test, cfg["n_test"]), dtype=float)
    sizes = al.sizes
    score = Scorer(plant, sizes.horizon, sizes.n_steps, problem.C, sizes.eps)
    return [float(score(theta, test_x0)[0].mean()) for theta in problem.controllers.values()]


def plant_table(results: Path, run: str = "prefmpc/pool") -> dict[str, Any]:
    """``run``'s final MPC, the best and the median C^0 of every seed, and their differences."""
    doc = json.loads(Path(results).read_text())
    seeds = sorted(doc["seeds"], key=int)
    final = [doc["seeds"][s]["strategies"][run]["final"]["test"] for s in seeds]
    best = [doc["seeds"][s]["best_c0"]["final"]["test"] for s in seeds]
    learned = np.array([f["mean_settling"] for f in final])
    best_c0 = np.array([b["mean_settling"] for b in best])
    median_c0 = np.array([float(np.median(c0_test_means(doc, int(s)))) for s in seeds])
    return {
        "plant": doc["config"]["plant"],
        "run": run,
        "seeds": len(seeds),
        "n_steps": doc["config"]["al"]["n_steps"],
        "learned": ci95(learned),
        "best_c0": ci95(best_c0),
        "median_c0": ci95(median_c0),
        "learned_minus_best": ci95(learned - best_c0),
        "learned_minus_median": ci95(learned - median_c0),
        "unsettled": {
            "learned": sum(f["unsettled"] for f in final),
            "best_c0": sum(b["unsettled"] for b in best),
        },
        "per_seed": {
            "learned": learned.tolist(),
            "best_c0": best_c0.tolist(),
            "median_c0": median_c0.tolist(),
        },
    }


def taste_table(results: Path, oracle: str, run: str = "prefmpc/pool") -> dict[str, Any]:
    """``run`` answered by the taste ``oracle`` (its entry ``run@oracle``): its final MPC, the
    best C^0 by that taste (picked on the evaluation states) and the median C^0 member, each by
    the taste's mean score on the test states, their paired differences, the seeds where the
    learned MPC is worse than the best C^0, and the gap closed of the pooled means,
    (best - learned) / (best - ceiling) of the means over seeds: the per-seed ratio of the
    experiment's tables is unstable where a seed's gap is tiny."""
    doc = json.loads(Path(results).read_text())
    seeds = sorted(doc["seeds"], key=int)
    name = f"{run}@{oracle}" if oracle != "paper" else run
    learned = np.array([doc["seeds"][s]["strategies"][name]["taste"]["final_test"] for s in seeds])
    by_taste = [doc["seeds"][s]["best_c0"]["tastes"][oracle] for s in seeds]
    best_c0 = np.array([b["test_mean"] for b in by_taste])
    median_c0 = np.array([float(np.median(list(b["c0_test_means"].values()))) for b in by_taste])
    ceiling = np.array([doc["seeds"][s]["ceilings"][oracle]["test_mean"] for s in seeds])
    return {
        "plant": doc["config"]["plant"],
        "run": name,
        "oracle": oracle,
        "seeds": len(seeds),
        "learned": ci95(learned),
        "best_c0": ci95(best_c0),
        "median_c0": ci95(median_c0),
        "ceiling": ci95(ceiling),
        "learned_minus_best": ci95(learned - best_c0),
        "learned_minus_median": ci95(learned - median_c0),
        "worse_than_best": int((learned > best_c0).sum()),
        "better_than_median": int((learned < median_c0).sum()),
        "gap_closed_of_means": float(
            (best_c0.mean() - learned.mean()) / (best_c0.mean() - ceiling.mean())
        ),
        "per_seed": {
            "learned": learned.tolist(),
            "best_c0": best_c0.tolist(),
            "median_c0": median_c0.tolist(),
            "ceiling": ceiling.tolist(),
        },
    }


def taste_markdown(tables: list[dict[str, Any]]) -> str:
    """The tables of `taste_table` as one Markdown table (means ± 95% CI over the seeds)."""

    def pm(stat: dict[str, float]) -> str:
        return f"{stat['mean']:.1f} ± {stat['ci95']:.1f}"

    rows = [
        [t["plant"], t["oracle"], pm(t["learned"]), pm(t["best_c0"]), pm(t["median_c0"]),
         pm(t["ceiling"]), pm(t["learned_minus_best"]), pm(t["learned_minus_median"]),
         f"{t['worse_than_best']}/{t['seeds']}", f"{t['gap_closed_of_means']:.0%}"]
        for t in tables
    ]  # fmt: skip
    headers = ["plant", "taste", "learned", "best C^0", "median C^0", "ceiling", "learned - best",
               "learned - median", "worse than best", "gap closed (means)"]  # fmt: skip
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("dirs", nargs="+", type=Path, help="experiment folders (results.json)")
    parser.add_argument("--run", default="prefmpc/pool", help="the learned run to compare")
    parser.add_argument(
        "--oracle", action="append", default=[], help="a taste the experiment ran: its table"
    )
    parser.add_argument("--markdown", action="store_true", help="the taste tables in Markdown")
    args = parser.parse_args(argv)
    if args.markdown:
        if not args.oracle:
            parser.error("--markdown prints the taste tables: give --oracle")
        paths = [d / "results.json" for d in args.dirs]
        print(taste_markdown([taste_table(p, o, args.run) for p in paths for o in args.oracle]))
        return 0
    tables = [
        taste_table(d / "results.json", oracle, args.run)
        if oracle
        else plant_table(d / "results.json", args.run)
        for d in args.dirs
        for oracle in (args.oracle or [None])
    ]
    print(json.dumps(tables, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
