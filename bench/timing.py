"""Shared helpers of the benchmarks: wall-clock timing, figure rows, the table, BLAS info."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

from tabulate import tabulate


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    """(fn(), wall seconds)."""
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def median_time(fn: Callable[[], Any], repeats: int = 3) -> float:
    """Median wall seconds of ``repeats`` calls of ``fn`` (the machine is shared and noisy)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@dataclass
class Figure:
    """One benchmark figure beside its baseline measured in the same run.

    ``ratio`` is the speed-up of ``value`` over ``baseline`` (baseline / value for times,
    value / baseline for rates); ``target`` is ``("<=" | ">=", number)`` or None.
    """

    name: str
    value: float
    unit: str
    baseline: float | None = None
    baseline_name: str = ""
    higher_is_better: bool = False
    target: tuple[str, float] | None = None
    note: str = ""

    @property
    def ratio(self) -> float | None:
        if self.baseline is None or not self.value or not self.baseline:
            return None
        return self.value / self.baseline if self.higher_is_better else self.baseline / self.value

    @property
    def met(self) -> bool | None:
        if self.target is None:
            return None
        op, bound = self.target
        return self.value <= bound if op == "<=" else self.value >= bound

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["target"] = (
            None if self.target is None else {"op": self.target[0], "value": self.target[1]}
        )
        d["ratio"] = self.ratio
        d["met"] = self.met
        return d


def _num(v: float | None, unit: str) -> str:
    if v is None:
        return "-"
    if unit == "s":
        return f"{v:.3f} s"
    if abs(v) >= 1000:
        return f"{v:,.0f} {unit}"
    if unit == "x":  # a ratio
        return f"{v:.2f}x"
    return f"{v:.1f} {unit}"


def table(figures: list[Figure]) -> str:
    """Plain-text table: figure | value | baseline | ratio | target | met?"""
    head = ("figure", "value", "baseline", "ratio", "target", "met?")
    rows = []
    for f in figures:
        ratio = "-" if f.ratio is None else f"{f.ratio:.2f}x"
        target = "-" if f.target is None else f"{f.target[0]} {_num(f.target[1], f.unit)}"
        met = {None: "-", True: "yes", False: "NO"}[f.met]
        base = _num(f.baseline, f.unit) + (f" ({f.baseline_name})" if f.baseline_name else "")
        rows.append((f.name, _num(f.value, f.unit), base, ratio, target, met))
    out = [tabulate(rows, headers=head, tablefmt="presto", disable_numparse=True)]
    notes = [f"  {f.name}: {f.note}" for f in figures if f.note]
    return "\n".join(out + (["notes:", *notes] if notes else []))


def blas_info() -> dict[str, Any]:
    """Which BLAS runs (threadpoolctl) and the OPENBLAS_* variables that steer its kernel."""
    import os

    info: dict[str, Any] = {
        k: os.environ[k]
        for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS")
        if k in os.environ
    }
    try:
        import numpy  # noqa: F401  (loads its BLAS)
        from threadpoolctl import threadpool_info

        info["pools"] = [
            {k: p.get(k) for k in ("internal_api", "version", "architecture", "num_threads")}
            for p in threadpool_info()
        ]
    except ImportError:  # pragma: no cover
        info["pools"] = "threadpoolctl not installed"
    return info
