"""The fault-injection suite: its helpers importable, Hypothesis deterministic and quiet, and a
tally of the faults injected per kind written to artifacts/faults.json at the end."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).parent))

from fault_helpers import TALLY

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts"

# derandomized: CI and a developer draw the same examples; no example database on disk
settings.register_profile(
    "faults",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.load_profile("faults")


@pytest.fixture(scope="session", autouse=True)
def fault_tally():
    """After the suite: what was injected, per kind, and what came of it (docs/faults.md)."""
    yield TALLY
    if TALLY:
        ARTIFACTS.mkdir(exist_ok=True)
        path = ARTIFACTS / "faults.json"
        old = json.loads(path.read_text()) if path.exists() else {}
        path.write_text(json.dumps({**old, **TALLY}, indent=1, sort_keys=True) + "\n")
