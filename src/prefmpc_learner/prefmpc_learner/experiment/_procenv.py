"""Worker-process setup of the experiment: one thread per process, a progress queue.

Imports nothing heavy on purpose: a "spawn" worker unpickles `init_worker` (importing this
module) before the experiment module, so the thread variables below are in the environment
before numpy/OpenBLAS and JAX/XLA initialize.
"""

from __future__ import annotations

import os
from typing import Any

THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "XLA_FLAGS": "--xla_force_host_platform_device_count=1 --xla_cpu_multi_thread_eigen=false",
}
"""Environment of a worker process (set by `init_worker` when ``single_thread`` is on)."""

QUEUE: Any = None
"""The progress queue of this worker process (None outside a worker)."""


def init_worker(queue: Any, single_thread: bool = True) -> None:
    """ProcessPoolExecutor initializer: remember ``queue``; pin every thread pool to 1 thread."""
    global QUEUE
    QUEUE = queue
    if single_thread:
        os.environ.update(THREAD_ENV)
