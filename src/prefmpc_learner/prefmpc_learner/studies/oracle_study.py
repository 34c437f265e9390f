"""Running an oracle study (`pool_bound`, `search_ceiling`) over seeds and writing its document.

A study computes, per seed, one run that no learner could (it uses the oracle) and scores its
MPC on the experiment's test states of that seed; its ``results.json`` has the experiment's
layout, so ``experiment_compare`` pairs it with an experiment's runs seed by seed.
"""

from __future__ import annotations

import json
import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment import _procenv

__all__ = ["run_study"]


def _task(study: Callable[..., dict], config: ALConfig, options: dict[str, Any], seed: int) -> dict:
    """Worker body: one seed on one BLAS thread, as the experiment's workers run theirs."""
    with threadpool_limits(1):
        return study(seed, config, **options)


def run_study(
    study: Callable[..., dict],
    run: str,
    seeds: Sequence[int],
    config: ALConfig,
    options: dict[str, Any],
    jobs: int,
    out: Path,
) -> dict[str, Any]:
    """``study(seed, config, **options)`` for every seed in ``jobs`` spawned processes (JAX is
    not fork-safe); writes and returns the document with the results under the run ``run``.
    ``options`` must hold the experiment's "plant_name" and "n_test"."""
    work = partial(_task, study, config, options)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_procenv.init_worker) as pool:
        results = dict(zip(seeds, pool.map(work, seeds), strict=True))
    doc = {
        "config": {"plant": options["plant_name"], **options, "al": config.to_flat()},
        "seeds": {str(s): {"strategies": {run: r}} for s, r in results.items()},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(doc, indent=1))
    means = [r["final"]["test"]["mean_settling"] for r in results.values()]
    print(f"wrote {out / 'results.json'}: {run} test mean settling {np.mean(means):.2f} "
          f"over {len(means)} seeds")  # fmt: skip
    return doc
