"""The documentation site builds from nothing with warnings as errors, as `make docs` does.

Part of `make test` (so of CI) rather than a prerequisite of its target, so that a plain pytest
run checks the docs too: a broken page, cross-reference, autodoc import or docstring fails here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_site_builds_without_a_warning(tmp_path: Path) -> None:
    out = tmp_path / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-d",
         str(tmp_path / "doctrees"), str(ROOT / "docs"), str(out)],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-6000:]
    index = (out / "index.html").read_text()
    assert "prefmpc" in index
    for page in ("install", "graph", "method", "configuration", "results", "api", "changelog"):
        assert (out / f"{page}.html").is_file(), page
    reference = (out / "configuration.html").read_text()
    assert "--initial-size" in reference  # a flag read from the real parser
    assert "search_preference" in reference  # an ALConfig field, generated
