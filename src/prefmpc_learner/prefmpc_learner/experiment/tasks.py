"""What a Dask worker runs: one task of a sweep (a run's loop on a seed, the seed's best C^0, or a
taste's ceiling for the whole sweep).

`run_task` is the whole body of a task and a function of its arguments alone: it rebuilds the
seed's data (`seed.seed_data`), runs the loop on one BLAS thread and returns the result as it
reads back from JSON. Where the worker sees the sweep's store (the same ``OUT/loops``, told
apart by the store's id: a shared file system, and always on a local cluster) it also writes
the result there as the loop ends, and a task whose result is already stored returns it
without running again (the scheduler runs a task again when the worker holding its result
died before the driver had it).
"""

from __future__ import annotations

import os
import resource
import socket
import time
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from prefmpc_learner.experiment import _procenv
from prefmpc_learner.experiment.config import BEST_C0, ExperimentConfig
from prefmpc_learner.experiment.store import LoopStore, Task
from prefmpc_learner.jsonio import reread

__all__ = [
    "CEILING",
    "VersionMismatchError",
    "WorkerSetup",
    "run_task",
    "version_difference",
    "versions",
]


class VersionMismatchError(RuntimeError):
    """A worker whose packages or code differ from the driver's: its numbers could differ."""


class WorkerSetup(WorkerPlugin):
    """Sets a worker process's thread variables (`_procenv.THREAD_ENV`) when it joins a cluster
    that prefmpc did not start, before a task loads numpy's BLAS or JAX's XLA."""

    name = "prefmpc-worker-setup"

    def setup(self, worker: Any) -> None:
        os.environ.update(_procenv.THREAD_ENV)


def versions() -> dict[str, str]:
    """What a worker's numbers depend on: Python's and the libraries' versions, and the digest
    of the project's sources (`_procenv.sources_digest`)."""
    return {**_procenv.versions(), "prefmpc sources": _procenv.sources_digest()[:16]}


def version_difference(mine: dict[str, str], theirs: dict[str, str]) -> str:
    """The entries in which two `versions` differ, "name mine/theirs", or "" if none."""
    keys = sorted({*mine, *theirs})
    return ", ".join(f"{k} {mine.get(k)}/{theirs.get(k)}" for k in keys
                     if mine.get(k) != theirs.get(k))  # fmt: skip


def _store(store: tuple[str, str] | None) -> LoopStore | None:
    """The sweep's store, where this process sees it (its root, with the same id)."""
    if store is None:
        return None
    found = LoopStore(store[0])
    return found if found.sweep_id() == store[1] else None


CEILING = "ceiling/"
"""Prefix of the run name of a taste's ceiling task (seed None): "ceiling/<oracle>"."""


def _ceiling(config: ExperimentConfig, oracle: str, cache: str | None) -> dict[str, Any]:
    """The ceiling of the taste ``oracle`` (`taste_measure.taste_ceilings`), its theta as a
    dict."""
    from prefmpc_learner.experiment.taste_measure import exact_tastes, taste_ceilings
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    tastes = exact_tastes((oracle,), plant, config.al, config.oracle_options)
    sizes = config.al.sizes
    (found,) = taste_ceilings(config.plant, tastes, config.oracle_options,
                              budget=config.ceiling_budget, n_train=config.ceiling_states,
                              horizon=sizes.horizon, n_steps=sizes.n_steps,
                              cache=None if cache is None else Path(cache)).values()  # fmt: skip
    return {**found, "theta": found["theta"].to_dict()}


def _compute(config: ExperimentConfig, task: Task, inputs: dict[str, Any]) -> dict[str, Any]:
    from prefmpc_learner.experiment.seed import run_best_c0, run_loop
    from prefmpc_mpc.theta import Theta

    if task.seed is None:
        return _ceiling(config, task.run.removeprefix(CEILING), inputs.get("ceiling_cache"))
    if task.run == BEST_C0:
        ceilings = {o: Theta.from_dict(t) for o, t in inputs.get("ceilings", {}).items()}
        return run_best_c0(config, task.seed, ceilings)
    run = next(r for r in config.runs() if r.name == task.run)
    return run_loop(config, task.seed, run)


def run_task(
    config: ExperimentConfig,
    task: Task,
    driver: dict[str, str],
    store: tuple[str, str] | None = None,
    inputs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The result of ``task``: `seed.run_loop`, `seed.run_best_c0` or a taste's ceiling as JSON
    reads it back, with where it ran and the worker's peak memory so far under ``"worker"``.

    Args:
        config: the sweep.
        task: the seed and run.
        driver: the driver's `versions`; a worker whose differ refuses the task
            (`VersionMismatchError`).
        store: (root, id) of the sweep's store, or None.
        inputs: what the task needs from others: a best C^0's "ceilings" ({oracle: theta
            dict}), a ceiling's "ceiling_cache" (a folder, or None).
    """
    from threadpoolctl import threadpool_limits

    diff = version_difference(driver, versions())
    if diff:
        raise VersionMismatchError(
            f"worker {socket.gethostname()} runs other code than the driver (driver/worker: "
            f"{diff}); start the workers from the driver's environment"
        )
    found = _store(store)
    if found is not None and (done := found.load(task)) is not None:
        return done
    if found is not None:
        found.journal("start", task)
    started = time.time()
    with threadpool_limits(1):
        result = reread(_compute(config, task, inputs or {}))
    result["worker"] = {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "started": started,
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    if found is not None:
        found.save(task, result)
        found.journal("finish", task)
    return result
