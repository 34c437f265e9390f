"""The sweep's store under ``--out``: one file per finished loop, written as it finishes, so that a
killed sweep loses only the loops that were running and ``--resume`` runs only what is missing.

Layout of ``OUT/loops/``:

- ``sweep.json``: the store's id (a random name: a worker that reads the same id sees the same
  store) and what the loops were run with (`ExperimentConfig.settings`: everything but the
  sweep's axes); a store answers only a sweep of the same settings, whose axes may differ (more
  seeds, another strategy: a loop's result depends only on the settings, its seed and its run).
- ``<seed>/<run name, %-quoted>.json``: one finished task (`tasks.run_task`'s result), written
  to a temporary file and renamed, so a file is either whole or absent; ``sweep/`` holds the
  tasks of no seed (a taste's ceiling).
- ``journal/<host>-<pid>.jsonl``: each process that ran loops appends "start" and "finish"
  lines (one writer per file); the driver counts from them the loops that ran more than once.
"""

from __future__ import annotations

import json
import os
import socket
import uuid
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import quote, unquote

from prefmpc_learner.jsonio import dumps, reread, write_whole

__all__ = ["SWEEP_WIDE", "LoopStore", "StoreError", "Task"]

STORE_SCHEMA = 1


class StoreError(RuntimeError):
    """The store under ``--out`` cannot take this sweep (another sweep's, or a resume without
    a store)."""


SWEEP_WIDE = "sweep"
"""The folder (and key prefix) of the tasks of no seed: a taste's ceiling."""


class Task(NamedTuple):
    """One task of a sweep: the loop of run ``run`` (or the best C^0) on ``seed``, or with seed
    None a task of the whole sweep (``run`` = "ceiling/<oracle>")."""

    seed: int | None
    run: str

    @property
    def folder(self) -> str:
        return SWEEP_WIDE if self.seed is None else str(self.seed)

    @property
    def key(self) -> str:
        """A name unique within a sweep (the Dask key, the journal's)."""
        return f"{self.folder}/{self.run}"


class LoopStore:
    """The files of one sweep under ``root`` (``OUT/loops``)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()

    @property
    def _meta(self) -> Path:
        return self.root / "sweep.json"

    def path(self, task: Task) -> Path:
        return self.root / task.folder / f"{quote(task.run, safe='')}.json"

    def open(self, settings: dict[str, Any], resume: bool) -> None:
        """Take the store for a sweep of ``settings``: a new one (or one without finished
        loops), or with ``resume`` the same sweep's; `StoreError` otherwise, naming what
        differs."""
        wanted = reread({"schema": STORE_SCHEMA, "settings": settings})
        done = sum(1 for _ in self.finished())
        if done:
            if not resume:
                raise StoreError(
                    f"{self.root.parent} already holds {done} finished loop(s) of a sweep: "
                    "--resume continues it, or choose another --out"
                )
            held = json.loads(self._meta.read_text())
            held.pop("id", None)
            if held != wanted:
                diff = sorted(
                    k
                    for k in {*held.get("settings", {}), *wanted["settings"]}
                    if held.get("settings", {}).get(k) != wanted["settings"].get(k)
                )
                raise StoreError(
                    f"{self.root.parent} holds loops of another sweep (it differs in "
                    f"{', '.join(diff) or 'the store schema'}): resume it with its own "
                    "settings, or choose another --out"
                )
            return
        known = self.sweep_id()  # a store without finished loops keeps its id, not settings
        folder = self.root.parent
        if resume and known is None and folder.is_dir() and any(folder.iterdir()):
            raise StoreError(f"--resume: {folder} holds no sweep store (loops/)")
        write_whole(self._meta, dumps({"id": known or uuid.uuid4().hex, **wanted}))

    def sweep_id(self) -> str | None:
        """The store's id, None where there is no store (or it is not readable here)."""
        try:
            return str(json.loads(self._meta.read_text())["id"])
        except (OSError, ValueError, KeyError):
            return None

    def finished(self) -> Iterator[Task]:
        """The tasks with a result file."""
        if not self.root.is_dir():
            return
        for folder in sorted(self.root.iterdir()):
            if folder.is_dir() and (folder.name.isdigit() or folder.name == SWEEP_WIDE):
                seed = None if folder.name == SWEEP_WIDE else int(folder.name)
                for f in sorted(folder.glob("*.json")):
                    yield Task(seed, unquote(f.name[: -len(".json")]))

    def load(self, task: Task) -> dict[str, Any] | None:
        """The stored result of ``task``, or None."""
        try:
            text = self.path(task).read_text()
        except FileNotFoundError:
            return None
        result: dict[str, Any] = json.loads(text)
        return result

    def save(self, task: Task, result: dict[str, Any]) -> None:
        """Store ``result`` (a JSON-normalized task result) atomically."""
        write_whole(self.path(task), dumps(result))

    def journal(self, event: str, task: Task) -> None:
        """Append ``event`` ("start" or "finish") of ``task`` to this process's journal."""
        path = self.root / "journal" / f"{socket.gethostname()}-{os.getpid()}.jsonl"
        path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps({"event": event, "seed": task.seed, "run": task.run})
        with path.open("a") as f:
            f.write(line + "\n")

    def finishes(self, tasks: Iterable[Task]) -> dict[Task, int]:
        """How many times each of ``tasks`` ran to its end, by the journals."""
        counts = dict.fromkeys(tasks, 0)
        for path in sorted((self.root / "journal").glob("*.jsonl")):
            for line in path.read_text().splitlines():
                try:
                    entry = json.loads(line)
                except json.JSONDecodeError:  # a line cut by a kill
                    continue
                seed = entry["seed"]
                task = Task(None if seed is None else int(seed), str(entry["run"]))
                if entry["event"] == "finish" and task in counts:
                    counts[task] += 1
        return counts
