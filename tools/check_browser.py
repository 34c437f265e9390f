#!/usr/bin/env python3
"""`make test`'s first step: the browser test drives Debian's Chromium through its chromedriver,
which no pip package installs. When they are missing and apt-get can run without a password
(root, as in a container or CI, or passwordless sudo), install them as `.ci/run` does; otherwise
stop, before anything else runs, with one line that says what to install."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

BROWSER = Path("/usr/bin/chromium")
DRIVER = Path("/usr/bin/chromedriver")  # Debian's chromium-driver
PACKAGES = ("chromium", "chromium-driver")


def missing(browser: Path = BROWSER, driver: Path = DRIVER) -> str | None:
    """The one line that says what to install, or None when both are there."""
    absent = [str(p) for p in (browser, driver) if not os.access(p, os.X_OK)]
    if not absent:
        return None
    return (
        f"make test: no {' and no '.join(absent)}: the browser test needs Debian's Chromium "
        f"and its driver; install them with: sudo apt-get install {' '.join(PACKAGES)}"
    )


def install_commands(
    euid: int, which: Callable[[str], str | None] = shutil.which
) -> list[list[str]] | None:
    """The apt-get commands that install the packages without asking for a password, or None
    where there are none (no apt-get; neither root nor sudo)."""
    if which("apt-get") is None:
        return None
    if euid == 0:
        prefix = []
    elif which("sudo") is not None:
        prefix = ["sudo", "-n"]  # -n: fail rather than prompt for a password
    else:
        return None
    return [
        [*prefix, "apt-get", "update", "-qq"],
        [*prefix, "apt-get", "install", "-y", "-qq", *PACKAGES],
    ]


def main() -> None:
    problem = missing()
    if problem is None:
        return
    commands = install_commands(os.geteuid())
    if commands is not None:
        print(f"make test: installing {' and '.join(PACKAGES)} for the browser test", flush=True)
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        for command in commands:  # apt's progress only where a step fails
            done = subprocess.run(command, env=env, capture_output=True, text=True)
            if done.returncode:
                sys.stderr.write(done.stdout + done.stderr)
                break
        else:
            problem = missing()
    if problem:
        sys.exit(problem)


if __name__ == "__main__":
    main()
