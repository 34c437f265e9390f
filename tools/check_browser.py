#!/usr/bin/env python3
"""`make test`'s first step: the browser test drives Debian's Chromium through its chromedriver,
which no pip package installs; say what to install before anything else runs."""

from __future__ import annotations

import os
import sys
from pathlib import Path

BROWSER = Path("/usr/bin/chromium")
DRIVER = Path("/usr/bin/chromedriver")  # Debian's chromium-driver


def missing(browser: Path = BROWSER, driver: Path = DRIVER) -> str | None:
    """The one line that says what to install, or None when both are there."""
    absent = [str(p) for p in (browser, driver) if not os.access(p, os.X_OK)]
    if not absent:
        return None
    return (
        f"make test: no {' and no '.join(absent)}: the browser test needs Debian's Chromium "
        "and its driver; install them with: sudo apt-get install chromium chromium-driver"
    )


if __name__ == "__main__":
    problem = missing()
    if problem:
        sys.exit(problem)
