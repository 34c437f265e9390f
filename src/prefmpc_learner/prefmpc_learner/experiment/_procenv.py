"""Worker-process setup of the experiment and its studies: one thread per process, and the
versions that a worker's numbers depend on.

Imports nothing heavy on purpose: a "spawn" worker unpickles `init_worker` (importing this
module) before the experiment module, so the thread variables below are in the environment
before numpy/OpenBLAS and JAX/XLA initialize.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from functools import cache
from pathlib import Path

THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "XLA_FLAGS": "--xla_force_host_platform_device_count=1 --xla_cpu_multi_thread_eigen=false",
}
"""Environment of a worker process (set by `init_worker` when ``single_thread`` is on)."""

PACKAGES = ("numpy", "scipy", "jax", "jaxlib", "osqp")
"""The libraries whose versions ``results.json`` records."""
SOURCES = ("prefmpc_common", "prefmpc_plant", "prefmpc_mpc", "prefmpc_learner")
"""The project's packages whose code a loop runs (`sources_digest`)."""


def init_worker(single_thread: bool = True) -> None:
    """ProcessPoolExecutor initializer: pin every thread pool to 1 thread."""
    if single_thread:
        os.environ.update(THREAD_ENV)


def versions() -> dict[str, str]:
    """Python's and `PACKAGES`' versions ("absent" for one not installed)."""
    import importlib.metadata as md

    out = {"python": sys.version.split()[0]}
    for pkg in PACKAGES:
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "absent"
    return out


@cache
def sources_digest() -> str:
    """SHA-256 of the names and contents of the Python files of `SOURCES` as this process
    imports them: two processes with the same digest run the same loop code."""
    h = hashlib.sha256()
    for name in SOURCES:
        spec = importlib.util.find_spec(name)
        roots = [] if spec is None else list(spec.submodule_search_locations or [])
        for root in roots:
            for path in sorted(Path(root).rglob("*.py")):
                h.update(f"{name}/{path.relative_to(root)}".encode())
                h.update(path.read_bytes())
    return h.hexdigest()
