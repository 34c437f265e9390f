"""A durable, append-only JSON-lines log: each record is on disk (fsync) before it counts.

One JSON object per line, so a crash loses at most a partly written last line, which `load`
skips with a warning instead of failing (and which opening the log ends, so that the next record
starts on a line of its own). A log that cannot be written (a read-only folder) fails
when it is opened, not at its first record; a record that cannot be written (a full disk) fails
with DurableLogError naming the file, and leaves the file as it was before that record.
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
from pathlib import Path
from typing import Any


class DurableLogError(OSError):
    """The log's file cannot be written; the text names the file and the system's reason."""


class DurableLog:
    """Appends records to `path` (JSON lines) and reads them back (labels, queries, answers)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self.path.open("a+b") as f:  # writable: a read-only folder fails here
                if f.tell() > 0:
                    f.seek(-1, os.SEEK_END)
                    if f.read(1) != b"\n":  # a line cut by a crash: end it, keep what follows
                        f.write(b"\n")
        except OSError as exc:
            raise DurableLogError(exc.errno, f"cannot write {self.path}: {_reason(exc)}") from exc

    def append(self, record: dict[str, Any]) -> None:
        """Write one record and fsync before returning; DurableLogError if it cannot."""
        line = memoryview((json.dumps(record, sort_keys=True) + "\n").encode())
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise DurableLogError(exc.errno, f"cannot write {self.path}: {_reason(exc)}") from exc
        try:
            start = os.fstat(fd).st_size
            while line:
                line = line[os.write(fd, line) :]
            os.fsync(fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, start)  # no partial line for the next record to run into
            raise DurableLogError(exc.errno, f"cannot write {self.path}: {_reason(exc)}") from exc
        finally:
            os.close(fd)

    def load(self) -> list[dict[str, Any]]:
        """Every complete record written so far, in order."""
        if not self.path.exists():
            return []
        records = []
        for number, line in enumerate(self.path.read_text(encoding="utf-8").splitlines(), 1):
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                warnings.warn(f"{self.path}:{number}: skipped a damaged line", stacklevel=2)
        return records


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)
