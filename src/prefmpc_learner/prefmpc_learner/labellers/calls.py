"""Asking a labeller safely: a label or a `LabellerError` that names the labeller and the query.

A labeller is code a user may have written. `GuardedLabeller.ask` turns each way it can fail
into one error with the labeller's name and the query: it raises, it returns something that is
not a label (None, 2, NaN, a string, ...), or it does not answer within ``timeout`` seconds. A
call with a time limit runs in a daemon thread of its own, so a hung labeller cannot hold up
the caller (it cannot be stopped either: its thread is left behind, and after
`MAX_HUNG` hung calls the labeller is not asked again). What it answered before is the caller's
and is never touched here.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from prefmpc_learner.labellers.protocol import LABELS, Labeller
from prefmpc_learner.trajectory import Trajectory

__all__ = ["DEFAULT_TIMEOUT", "MAX_HUNG", "GuardedLabeller", "LabellerError", "as_label"]

DEFAULT_TIMEOUT = 5.0
"""Seconds a labeller may take for one answer (the built-ins take microseconds)."""
MAX_HUNG = 3
"""Hung calls after which a labeller is not asked again (each leaves a thread behind)."""


class LabellerError(RuntimeError):
    """A labeller failed on a query; ``labeller`` and ``query`` say which and where. A driver
    that stops a run on it keeps what was answered: ``partial`` (the stopped run's result so
    far, its labels included) and ``finished`` (the runs that ended before it, by name)."""

    def __init__(self, labeller: str, query: str, problem: str) -> None:
        super().__init__(f"labeller {labeller!r} on {query}: {problem}")
        self.labeller, self.query, self.problem = labeller, query, problem
        self.partial: Any = None
        self.finished: dict[str, Any] = {}


def as_label(value: Any) -> float | None:
    """``value`` as a label (1.0, 0.0 or 0.5; a bool or a number equal to one), else None."""
    if isinstance(value, str | bytes) or value is None or np.ndim(value) != 0:
        return None
    try:
        label = float(value)
    except (TypeError, ValueError):
        return None
    return label if label in LABELS else None


def _describe_name(labeller: Labeller) -> str:
    try:
        return str(labeller.describe()["name"])
    except Exception:  # the user's describe(), whatever it raised: its type names it
        return type(labeller).__name__


class GuardedLabeller:
    """A labeller behind the checks of the module docstring.

    Args:
        labeller: the labeller asked.
        name: its name in messages (default: ``describe()["name"]``).
        timeout: seconds per answer; None or <= 0: no limit (the call runs in the caller's
            thread).
    """

    def __init__(
        self, labeller: Labeller, name: str | None = None, timeout: float | None = DEFAULT_TIMEOUT
    ) -> None:
        self.labeller = labeller
        self.name = _describe_name(labeller) if name is None else name
        self.timeout = None if timeout is None or timeout <= 0 else float(timeout)
        self.hung = 0

    def describe(self) -> dict[str, Any]:
        return self.labeller.describe()

    def ask(self, first: Trajectory, second: Trajectory, query: str = "a query") -> float:
        """The label of (first, second), or a `LabellerError` naming the labeller and query."""
        if self.hung >= MAX_HUNG:
            raise LabellerError(self.name, query, f"not asked: it hung {self.hung} times before")
        try:
            value = self._call(lambda: self.labeller.compare(first, second))
        except TimeoutError:
            self.hung += 1
            raise LabellerError(self.name, query, f"no answer within {self.timeout:g} s") from None
        except Exception as exc:  # the labeller's own error, whatever it is
            problem = f"raised {type(exc).__name__}: {exc}"
            raise LabellerError(self.name, query, problem) from exc
        label = as_label(value)
        if label is None:
            raise LabellerError(
                self.name,
                query,
                f"returned {value!r}, not a label: 1.0 (first "
                "preferred), 0.0 (second) or 0.5 (a tie)",
            )
        return label

    def _call(self, call: Callable[[], Any]) -> Any:
        if self.timeout is None:
            return call()
        outcome: dict[str, Any] = {}
        done = threading.Event()

        def run() -> None:
            try:
                outcome["value"] = call()
            except BaseException as exc:  # handed to the caller's thread below
                outcome["error"] = exc
            finally:
                done.set()

        threading.Thread(target=run, name=f"labeller {self.name}", daemon=True).start()
        if not done.wait(self.timeout):
            raise TimeoutError
        if "error" in outcome:
            raise outcome["error"]
        return outcome["value"]
