"""JSON as the results files hold it: plain types (numpy scalars and arrays as Python ones,
NaN and infinities as null) and the exact text of ``results.json``. A leaf: the experiment's
configuration, output and studies all stand on it."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable"]


def jsonable(obj: Any) -> Any:
    """Plain JSON types; NaN/inf become null; numpy scalars and arrays become Python ones."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def dumps(doc: dict[str, Any]) -> str:
    """The exact text of ``results.json`` (one space indentation, insertion order)."""
    return json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n"
