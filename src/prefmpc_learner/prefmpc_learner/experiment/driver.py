"""The experiment over many seeds, without ROS (``prefmpc experiment``): every loop a Dask task.

`run_experiment` makes one task per seed and run of an `ExperimentConfig`, one per seed for its
best C^0 and, with ``ceiling_budget``, one per scored taste for its ceiling (`tasks.run_task`;
a seed's best C^0 task, which scores the ceilings on its test states, waits for them). They run
on a Dask cluster (`cluster.open_client`: the embedded local one sized from ``jobs``, or a
running one by its address); each result is kept as it arrives (`store.LoopStore` under
``out``: a resumed sweep runs only what is missing); then each seed's tasks are joined
(`seed.assemble_seed`), summarized (`stats.summarize`) and written (`output.write_outputs`).
Results do not depend on where, in which order or how often a task ran: ``results.json`` is
identical byte for byte between runs of the same configuration (any ``jobs``, any cluster,
resumed or not) except its last top-level key ``"timing"``. A task that fails is reported with
its seed and settings as it fails while the others go on; a sweep with missing tasks
summarizes its complete seeds, names what is missing under ``"missing"`` (and in ``tables.md``)
and is `incomplete`.
"""

from __future__ import annotations

import time
import traceback
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from prefmpc_learner.experiment import _procenv
from prefmpc_learner.experiment.cluster import LOCAL, open_client
from prefmpc_learner.experiment.config import BEST_C0, ExperimentConfig
from prefmpc_learner.experiment.output import write_outputs
from prefmpc_learner.experiment.progress import SweepProgress
from prefmpc_learner.experiment.seed import assemble_seed
from prefmpc_learner.experiment.stats import summarize
from prefmpc_learner.experiment.store import LoopStore, Task
from prefmpc_learner.experiment.tasks import CEILING, run_task, versions

__all__ = ["SCHEMA_VERSION", "ceiling_tasks", "incomplete", "run_experiment", "sweep_tasks"]

SCHEMA_VERSION = 2
POLL_S = 0.25
"""Seconds between two looks at the cluster (finished tasks, running ones, workers)."""

LOST_RETRIES = 3
"""Times a task whose future is lost (its worker died holding it, the scheduler forgot it) is
submitted again when the store does not hold its result."""


def sweep_tasks(config: ExperimentConfig) -> list[Task]:
    """Every task of the seeds of ``config``, seed by seed: its runs in run order, then its best
    C^0 (the order of submission, so a stopped sweep has whole seeds)."""
    names = [r.name for r in config.runs()]
    return [Task(s, name) for s in config.seeds for name in (*names, BEST_C0)]


def ceiling_tasks(config: ExperimentConfig) -> list[Task]:
    """One task per scored taste among the oracles when ``config.ceiling_budget`` > 0."""
    if config.ceiling_budget <= 0:
        return []
    from prefmpc_learner.experiment.taste_measure import exact_tastes
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    scored = exact_tastes(config.oracles, plant, config.al, config.oracle_options)
    return [Task(None, f"{CEILING}{oracle}") for oracle in scored]


def incomplete(doc: dict[str, Any]) -> bool:
    """Whether ``doc`` misses tasks (its "missing" entries)."""
    return bool(doc.get("missing"))


def _describe(config: ExperimentConfig, task: Task) -> str:
    run = next((r for r in config.runs() if r.name == task.run), None)
    if run is None:
        return task.run if task.seed is None else f"seed {task.seed}, {task.run}"
    return (f"seed {task.seed}, run {run.name} (recipe {run.recipe}, strategy {run.strategy}, "
            f"diversity {run.diversity}, flip {run.flip_prob:g}, oracle {run.oracle})")  # fmt: skip


def _failure(exc: BaseException, tb: Any) -> dict[str, Any]:
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        reason = (f"its worker died {exc.allowed_failures + 1} times running it (out of "
                  "memory, or a crash of the worker process)")  # fmt: skip
    else:
        reason = f"{type(exc).__name__}: {exc}"
    return {"error": reason, "traceback": "".join(traceback.format_tb(tb)) if tb else None}


class _StoppedError(RuntimeError):
    """The sweep cannot go on (no workers, the scheduler lost)."""


class _Sweep:
    """The tasks of one call on a client: submitted, collected into ``results`` (and the store)
    or ``failures`` as they finish; the best C^0 tasks held until the ceilings are in."""

    def __init__(
        self,
        client: Any,
        config: ExperimentConfig,
        store: LoopStore | None,
        results: dict[Task, dict[str, Any]],
        ceiling_cache: str | None,
    ) -> None:
        self.client, self.config, self.store, self.results = client, config, store, results
        self.ceiling_cache = ceiling_cache
        self.failures: dict[Task, dict[str, Any]] = {}
        self.driver = versions()
        self.ref = None if store is None else (str(store.root), store.sweep_id())
        self.token = uuid.uuid4().hex[:8]
        self.futures: dict[Any, Task] = {}
        self.resubmitted: dict[Task, int] = {}
        self.ready: Any = None

    def submit(self, tasks: Sequence[Task], ready: Any) -> None:
        """Submit ``tasks`` to the cluster; their futures join ``ready`` (`as_completed`)."""
        ceilings = {t.run.removeprefix(CEILING): r["theta"] for t, r in self.results.items()
                    if t.seed is None}  # fmt: skip
        for task in tasks:
            inputs: dict[str, Any] = {}
            if task.seed is None:
                inputs["ceiling_cache"] = self.ceiling_cache
            elif task.run == BEST_C0:
                inputs["ceilings"] = ceilings
            fut = self.client.submit(run_task, self.config, task, self.driver, self.ref, inputs,
                                     key=self._key(task))  # fmt: skip
            self.futures[fut] = task
            ready.add(fut)

    def _key(self, task: Task) -> str:
        """The task's key on the cluster, a new one for each time it is submitted again."""
        again = self.resubmitted.get(task, 0)
        return f"prefmpc-{self.token}-{task.key}" + (f"-again{again}" if again else "")

    def collect(self, fut: Any, bar: SweepProgress) -> None:
        task = self.futures.pop(fut)
        if fut.status == "finished":
            result = fut.result()
            if self.store is not None and not self.store.path(task).exists():
                self.store.save(task, result)  # a worker that does not see the store
            self.results[task] = result
            bar.finished(task.key)
        elif fut.status == "error" or not self._recover(task, bar):
            exc = fut.exception() if fut.status == "error" else None
            lost = {"error": f"lost ({fut.status})", "traceback": None}
            self.failures[task] = _failure(exc, fut.traceback()) if exc is not None else lost
            bar.fail(f"failed: {_describe(self.config, task)}: {self.failures[task]['error']}")
        fut.release()

    def _recover(self, task: Task, bar: SweepProgress) -> bool:
        """A lost future's task: its stored result if its worker saved it before it died, else
        the task submitted again (at most `LOST_RETRIES` times). False when neither."""
        saved = None if self.store is None else self.store.load(task)
        if saved is not None:
            self.results[task] = saved
            bar.finished(task.key)
            return True
        if self.resubmitted.get(task, 0) >= LOST_RETRIES:
            return False
        self.resubmitted[task] = self.resubmitted.get(task, 0) + 1
        self.submit([task], self.ready)
        return True

    def run(self, todo: Sequence[Task], bar: SweepProgress, timeout: float) -> None:
        """Run ``todo`` to its end; `_StoppedError` when the cluster has had no worker for
        ``timeout`` seconds or the scheduler is gone. The best C^0 tasks start once every
        ceiling of ``todo`` finished (none if one failed: they would lack its scores)."""
        from distributed import as_completed

        ceilings = [t for t in todo if t.seed is None]
        held = [t for t in todo if t.run == BEST_C0] if ceilings else []
        ready = self.ready = as_completed()
        self.submit([t for t in todo if t not in held], ready)
        alone_since, shown = None, 0.0
        while self.futures or held:
            for fut in ready.next_batch(block=False) if ready.has_ready() else ():
                self.collect(fut, bar)
            if held and not any(t in self.futures.values() for t in ceilings):
                if all(t in self.results for t in ceilings):
                    self.submit(held, ready)
                else:
                    for task in held:
                        self.failures[task] = {"error": "not run: a taste's ceiling failed",
                                               "traceback": None}  # fmt: skip
                held = []
            now = time.monotonic()
            if now - shown >= 1.0:
                shown = now
                try:
                    workers = len(self.client.nthreads())
                    running = sum(len(keys) for keys in self.client.processing().values())
                except OSError as exc:
                    raise _StoppedError(f"lost the Dask scheduler ({exc})") from None
                bar.status(running, workers)
                if workers:
                    alone_since = None
                elif alone_since is None:
                    alone_since = now
                elif now - alone_since > timeout:
                    raise _StoppedError(f"the cluster has had no worker for {timeout:g} s")
            time.sleep(POLL_S)


def _timing(
    doc_seeds: dict[str, dict[str, Any]],
    results: dict[Task, dict[str, Any]],
    ran: set[Task],
    store: LoopStore | None,
    tasks: Sequence[Task],
    **extra: Any,
) -> dict[str, Any]:
    workers: dict[str, dict[str, Any]] = {}
    for task in [t for t in tasks if t in ran and t in results]:
        w = results[task]["worker"]
        entry = workers.setdefault(f"{w['host']}:{w['pid']}", {"loops": 0, "peak_mib": 0.0})
        entry["loops"] += 1
        entry["peak_mib"] = max(entry["peak_mib"], w["peak_mib"])
    twice = [] if store is None else [t.key for t, n in store.finishes(tasks).items() if n > 1]
    return {
        **extra,
        "per_seed_s": {s: seed.pop("timing") for s, seed in doc_seeds.items()},
        "ceiling_s": {
            t.run.removeprefix(CEILING): results[t]["seconds"]
            for t in tasks
            if t.seed is None and t in results
        },
        "loops": {
            "total": len(tasks),
            "ran": len(ran & set(results)),
            "resumed": len(set(results) - ran),
            "missing": len(tasks) - len(results),
            "finished_twice": twice,
        },
        "workers": workers,
    }


def _document(
    config: ExperimentConfig,
    tasks: Sequence[Task],
    results: dict[Task, dict[str, Any]],
    failures: dict[Task, dict[str, Any]],
    stopped: str | None,
) -> dict[str, Any]:
    """``results.json`` but its timing: the complete seeds, the ceilings, what is missing."""
    names = [r.name for r in config.runs()]
    complete = [s for s in config.seeds
                if all(Task(s, n) in results for n in (*names, BEST_C0))]  # fmt: skip
    doc: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "config": {**config.to_dict(), "versions": _procenv.versions()},
        "seeds": {
            str(s): assemble_seed(config, {n: results[Task(s, n)] for n in (*names, BEST_C0)})
            for s in complete
        },
    }
    found = {t.run.removeprefix(CEILING): results[t] for t in tasks
             if t.seed is None and t in results}  # fmt: skip
    if found:
        doc["ceilings"] = {
            o: {"theta": e["theta"], "train_score": e["train_score"],
                "evaluations": e["evaluations"], "settings": e["settings"]}
            for o, e in found.items()
        }  # fmt: skip
    missing = [t for t in tasks if t not in results]
    if missing:
        doc["missing"] = [{"seed": t.seed, "run": t.run,
                           **failures.get(t, {"error": stopped or "not run", "traceback": None})}
                          for t in missing]  # fmt: skip
    doc["summary"] = summarize(doc) if complete else None
    return doc


def run_experiment(
    config: ExperimentConfig,
    jobs: int | None = None,
    *,
    scheduler: str = LOCAL,
    progress: bool = True,
    out: str | Path | None = None,
    resume: bool = False,
    timeout: float = 30.0,
    ceiling_cache: str | Path | None = None,
) -> dict[str, Any]:
    """Run every task of ``config`` on a Dask cluster, summarize, optionally write ``out``.

    Args:
        config: the experiment.
        jobs: workers of the local cluster (default ``os.cpu_count()``; 1 = one worker thread
            in this process); None with a scheduler address.
        scheduler: "local" (an embedded `distributed.LocalCluster`) or the address of a
            running Dask scheduler.
        progress: the progress bar on stderr (shown only on a terminal); failures are
            always reported there.
        out: directory of the outputs and of the store of finished tasks (``out/loops``);
            None keeps nothing (no resume).
        resume: continue the sweep stored under ``out``: run only its missing tasks.
        timeout: seconds to reach the scheduler and to wait for a worker.
        ceiling_cache: a folder where the tastes' ceiling searches are kept and found again
            (`taste_measure.taste_ceilings`); it must be readable by the workers.

    Returns:
        The ``results.json`` document: {"schema", "config", "seeds", ["ceilings"],
        ["missing"], "summary", "timing"}; see `incomplete`.

    Raises:
        store.StoreError: ``out`` holds another sweep's loops, or loops without ``resume``.
        cluster.SchedulerError: the scheduler is unreachable or has no (matching) worker.
    """
    t0 = time.perf_counter()
    versions()  # the digest of the code this process runs, read before any worker starts
    tasks = [*ceiling_tasks(config), *sweep_tasks(config)]
    store = None if out is None else LoopStore(Path(out) / "loops")
    results: dict[Task, dict[str, Any]] = {}
    if store is not None:
        store.open(config.settings(), resume)
        if resume:
            results = {t: r for t in tasks if (r := store.load(t)) is not None}
    todo = [t for t in tasks if t not in results]
    failures: dict[Task, dict[str, Any]] = {}
    stopped, n_workers = None, 0
    with SweepProgress(len(tasks), len(results), progress) as bar:
        if todo:
            with open_client(scheduler, jobs, timeout) as client:
                n_workers = len(client.nthreads())
                cache = None if ceiling_cache is None else str(Path(ceiling_cache).resolve())
                sweep = _Sweep(client, config, store, results, cache)
                try:
                    sweep.run(todo, bar, timeout)
                except _StoppedError as exc:
                    stopped = str(exc)
                    bar.say(f"stopped: {stopped}")
                failures = sweep.failures
    doc = _document(config, tasks, results, failures, stopped)
    doc["timing"] = _timing(
        doc["seeds"], results, set(todo), store, tasks,
        total_s=time.perf_counter() - t0, jobs=n_workers, scheduler=scheduler,
    )  # fmt: skip
    if out is not None:
        write_outputs(doc, out)
    return doc
