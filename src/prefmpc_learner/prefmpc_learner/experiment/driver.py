"""The experiment over many seeds, without ROS (``prefmpc experiment``): seeds in parallel.

`run_experiment` runs `prefmpc_learner.experiment.seed.run_seed` for every seed of an
`ExperimentConfig` in worker processes, summarizes (`experiment_stats.summarize`) and writes
the files (`experiment_output.write_outputs`). The same configuration gives the same numbers
for any number of jobs; ``results.json`` is identical byte for byte between runs except its last
top-level key ``"timing"``.
"""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from functools import partial
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from prefmpc_learner.experiment import _procenv
from prefmpc_learner.experiment.config import ExperimentConfig
from prefmpc_learner.experiment.output import write_outputs
from prefmpc_learner.experiment.seed import run_seed
from prefmpc_learner.experiment.stats import summarize
from prefmpc_learner.experiment.taste_measure import exact_tastes, taste_ceilings
from prefmpc_mpc.theta import Theta

__all__ = ["SCHEMA_VERSION", "run_experiment"]

SCHEMA_VERSION = 2


def _seed_task(config: ExperimentConfig, seed: int, ceilings: dict[str, Theta]) -> dict[str, Any]:
    """Worker body: run one seed, reporting finished runs through the worker's queue."""
    queue = _procenv.QUEUE
    report = None if queue is None else (lambda name: queue.put((seed, name)))
    with threadpool_limits(1):
        return run_seed(config, seed, report, ceilings)


def _ceiling_task(config: ExperimentConfig, oracle: str, cache: Path | None) -> dict[str, Any]:
    """Worker body: the ceiling of one taste (`taste_measure.taste_ceilings`)."""
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    tastes = exact_tastes((oracle,), plant, config.al, config.oracle_options)
    with threadpool_limits(1):
        return taste_ceilings(config.plant, tastes, config.oracle_options,
                              budget=config.ceiling_budget, n_train=config.ceiling_states,
                              horizon=config.al.sizes.horizon, n_steps=config.al.sizes.n_steps,
                              cache=cache)  # fmt: skip


def _ceilings(
    config: ExperimentConfig, jobs: int, cache: Path | None, single_thread: bool
) -> dict[str, dict[str, Any]]:
    """Every scored taste's ceiling (none when ``config.ceiling_budget`` is 0), one task per
    taste on ``jobs`` processes."""
    if config.ceiling_budget <= 0:
        return {}
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    oracles = list(exact_tastes(config.oracles, plant, config.al, config.oracle_options))
    if jobs == 1 or len(oracles) == 1:
        found = [_ceiling_task(config, o, cache) for o in oracles]
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(oracles)), mp_context=ctx,
                                 initializer=_procenv.init_worker,
                                 initargs=(None, single_thread)) as pool:  # fmt: skip
            found = list(
                pool.map(_ceiling_task, [config] * len(oracles), oracles, [cache] * len(oracles))
            )
    return {o: entry for one in found for o, entry in one.items()}


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": sys.version.split()[0]}
    for pkg in ("numpy", "scipy", "jax", "jaxlib", "osqp"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "absent"
    return out


def run_experiment(
    config: ExperimentConfig,
    jobs: int | None = None,
    *,
    progress: bool = True,
    out: str | Path | None = None,
    single_thread: bool = True,
    ceiling_cache: str | Path | None = None,
) -> dict[str, Any]:
    """Run every seed of ``config`` (``jobs`` processes), summarize, optionally write ``out``.

    Args:
        config: the experiment.
        jobs: worker processes (default ``os.cpu_count()``, at most the number of seeds).
            With 1 the seeds run one after the other in this process; otherwise in a
            ``ProcessPoolExecutor`` with the "spawn" start method (JAX is not fork-safe).
        progress: a tqdm bar on stderr over the (seed, run) tasks (shown only on a TTY).
        out: directory for `write_outputs` (created); None writes nothing.
        single_thread: pin each worker process to one thread (OpenBLAS/OMP/MKL, XLA): the
            fastest on a small machine, as parallelism comes from the processes.

    Returns:
        The ``results.json`` document: {"schema", "config", "seeds", "summary", "timing"}.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    seeds = config.seeds
    jobs = max(1, min(int(jobs or os.cpu_count() or 1), len(seeds)))
    per_seed = len(config.runs()) + 1
    results: dict[int, dict[str, Any]] = {}
    bar = tqdm(
        total=len(seeds) * per_seed,
        desc="experiment",
        unit="run",
        file=sys.stderr,
        disable=None if progress else True,
        dynamic_ncols=True,
    )

    def tick(seed: int, name: str) -> None:
        bar.set_postfix_str(f"seed {seed} {name}", refresh=False)
        bar.update(1)

    found = _ceilings(config, jobs, None if ceiling_cache is None else Path(ceiling_cache),
                      single_thread)  # fmt: skip
    ceilings = {o: entry["theta"] for o, entry in found.items()}
    with bar:
        if jobs == 1:
            # one BLAS thread as in the workers: LAPACK's results (eigenvalues, the DARE) differ
            # in their last bits with the thread count, and results must not depend on --jobs
            with threadpool_limits(1):
                for seed in seeds:
                    results[seed] = run_seed(config, seed, partial(tick, seed), ceilings)
        else:
            ctx = multiprocessing.get_context("spawn")
            queue = ctx.Queue()

            def drain() -> None:
                while True:
                    try:
                        tick(*queue.get_nowait())
                    except queue_module.Empty:
                        return

            with ProcessPoolExecutor(
                max_workers=jobs,
                mp_context=ctx,
                initializer=_procenv.init_worker,
                initargs=(queue, single_thread),
            ) as pool:
                futures = {pool.submit(_seed_task, config, seed, ceilings): seed for seed in seeds}
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    drain()
                    for fut in done:
                        results[futures[fut]] = fut.result()
                time.sleep(0.05)
                drain()
            queue.close()
    timing = {
        "total_s": time.perf_counter() - t0,
        "jobs": jobs,
        "start_method": "in-process" if jobs == 1 else "spawn",
        "single_thread": bool(single_thread) if jobs > 1 else None,
        "per_seed_s": {str(s): results[s].pop("timing") for s in seeds},
        "ceiling_s": {o: entry["seconds"] for o, entry in found.items()},
    }
    doc = {
        "schema": SCHEMA_VERSION,
        "config": {**config.to_dict(), "versions": _versions()},
        "seeds": {str(s): results[s] for s in seeds},
    }
    if found:
        doc["ceilings"] = {
            o: {"theta": e["theta"].to_dict(), "train_score": e["train_score"],
                "evaluations": e["evaluations"], "settings": e["settings"]}
            for o, e in found.items()
        }  # fmt: skip
    doc["summary"] = summarize(doc)
    doc["timing"] = timing
    if out is not None:
        write_outputs(doc, out)
    return doc
