"""Intervals over seeds: the mean and 95% confidence half-width of a per-seed number
(Student t), and the label counts at which the runs are tabulated. A leaf of the experiment's
statistics (`stats`, `taste_stats`, `compare`)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["LABEL_MARKS", "ci95"]

LABEL_MARKS = (10, 20, 40, 80)
"""Label counts at which the runs' test settling is tabulated."""


def ci95(values: Iterable[float | None]) -> dict[str, Any]:
    """Mean and 95% CI half-width t_{0.975,n-1} s/sqrt(n) of the non-null ``values``.

    Returns {"n", "mean", "ci95", "std", "min", "max"}; ``ci95`` and ``std`` are null for
    n = 1, everything but n is null for n = 0.
    """
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    n = int(v.size)
    if n == 0:
        return {"n": 0, "mean": None, "ci95": None, "std": None, "min": None, "max": None}
    out = {"n": n, "mean": float(v.mean()), "ci95": None, "std": None}
    if n > 1:
        from scipy.stats import t

        s = float(v.std(ddof=1))
        out["std"] = s
        out["ci95"] = float(t.ppf(0.975, n - 1) * s / math.sqrt(n))
    out["min"], out["max"] = float(v.min()), float(v.max())
    return out
