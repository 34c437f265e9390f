"""JSON as the results files hold it: plain types (numpy scalars and arrays as Python ones,
NaN and infinities as null), the exact text of ``results.json``, and files written whole. A
leaf: the experiment's configuration, output, store and studies all stand on it."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable", "reread", "write_whole"]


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


def reread(doc: Any) -> Any:
    """``doc`` as it reads back from its JSON text (`dumps`): what a stored result becomes, so
    that a result computed now and one loaded from a file are the same objects."""
    return json.loads(dumps(doc))


def write_whole(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in its folder, flushed to disk, then
    renamed over ``path``: a reader (or a kill) never meets a file half written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
