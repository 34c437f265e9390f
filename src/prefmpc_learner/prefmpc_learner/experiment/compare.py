"""Paired differences between runs of two experiments that share their seeds.

An ablation is often a second experiment (other options, same seeds): its runs share each
seed's problem, test states and loop generators with the first one's, so a per-seed difference
is a paired comparison. ``python -m prefmpc_learner.experiment.compare A.json RUN_A B.json
RUN_B [...]`` prints, for each pair, RUN_A minus RUN_B on the test states with its 95% CI.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tabulate import tabulate

from prefmpc_learner.experiment.config import BEST_C0
from prefmpc_learner.experiment.intervals import ci95

__all__ = ["paired_difference"]

METRICS = ("mean_settling", "max_settling")


def _test(doc: dict[str, Any], seed: str, run: str) -> dict[str, Any]:
    block = doc["seeds"][seed]
    return (block[BEST_C0] if run == BEST_C0 else block["strategies"][run])["final"]["test"]


def _problem_config(doc: dict[str, Any]) -> dict[str, Any]:
    """The configuration that fixes each seed's problem and test states (not the options)."""
    al = doc["config"]["al"]
    sizes = ("n_controllers", "n_initial", "n_pool", "n_eval", "n_steps", "horizon", "eps")
    return {**{k: doc["config"][k] for k in ("n_test", "plant")}, **{k: al[k] for k in sizes}}


def paired_difference(a: dict[str, Any], run_a: str, b: dict[str, Any], run_b: str) -> dict:
    """Per seed ``run_a`` of ``a`` minus ``run_b`` of ``b`` on the test states, then `ci95`,
    over the seeds both experiments ran. Refuses experiments whose problems differ."""
    if _problem_config(a) != _problem_config(b):
        raise ValueError("the experiments' problems differ (sizes, plant or test states)")
    seeds = [s for s in a["seeds"] if s in b["seeds"]]
    if not seeds:
        raise ValueError("the experiments share no seed")
    return {
        m: ci95([_test(a, s, run_a)[m] - _test(b, s, run_b)[m] for s in seeds]) for m in METRICS
    }


def _cell(c: dict[str, Any]) -> str:
    return f"{c['mean']:+.2f}" + ("" if c["ci95"] is None else f" ± {c['ci95']:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m prefmpc_learner.experiment.compare",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("items", nargs="+", help="A.json RUN_A B.json RUN_B, repeated")
    args = parser.parse_args(argv)
    if len(args.items) % 4:
        parser.error("give groups of four: A.json RUN_A B.json RUN_B")
    rows = []
    docs: dict[str, dict] = {}
    try:
        for i in range(0, len(args.items), 4):
            pa, ra, pb, rb = args.items[i : i + 4]
            a, b = (docs.setdefault(p, json.loads(Path(p).read_text())) for p in (pa, pb))
            d = paired_difference(a, ra, b, rb)
            cells = [_cell(d[m]) for m in METRICS]
            rows.append([f"{ra} ({pa})", f"{rb} ({pb})", d[METRICS[0]]["n"], *cells])
    except (OSError, KeyError, ValueError) as exc:
        print(f"experiment_compare: error: {exc!r}", file=sys.stderr)
        return 2
    print(tabulate(rows, ["run", "minus", "seeds", *(f"test {m}" for m in METRICS)], "github"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
