"""One BLAS thread for the learner's algebra, whoever calls it.

Every matrix the learner touches is small (the 6 x 6 plant, 60 x 60 condensed QPs, a few hundred
labelled rows by 14 unknowns): a second OpenBLAS thread only adds synchronization (on a 2-core
host a candidate's condensed QP took 2.3 ms to build with two threads, 0.34 ms with one, and
the bench's AL iteration up to 2x longer; README, "Benchmarks"). It also makes
the learner's results independent of the caller's thread setting (LAPACK's eigenvalues and
solves differ in their last bits with the thread count): the direct driver, the graph and the
experiment's one-thread workers compute the same numbers.
"""

from __future__ import annotations

from typing import Any

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]

_CONTROLLER: list[ThreadpoolController] = []


def one_blas_thread() -> Any:
    """A context in which numpy's and scipy's OpenBLAS use one thread (threadpoolctl; ~30 us)."""
    if not _CONTROLLER:
        import scipy.linalg  # noqa: F401  scipy's own OpenBLAS, loaded before the controller looks

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")
