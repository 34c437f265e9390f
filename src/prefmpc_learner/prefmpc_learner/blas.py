"""One BLAS thread for the learner's algebra, whoever calls it.

Every matrix the learner touches is small (the 6 x 6 plant, 60 x 60 condensed QPs, a few hundred
labelled rows by 14 unknowns): a second OpenBLAS thread only adds synchronization. On a 2-core
host, in a profiled experiment seed, a candidate's condensed QP took 2.1 ms to build with two
threads and 0.25 ms with one (0.21 and 0.14 ms in isolation), and the bench's AL iteration
with random or pool sampling was 1.4-1.5x as long (docs/benchmarks.md).
It also makes the learner's results independent of the caller's thread setting (LAPACK's
eigenvalues and solves differ in their last bits with the thread count): the direct driver, the
graph and the experiment's one-thread workers compute the same numbers.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from functools import cache
from typing import Any

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]


@cache
def _controller() -> ThreadpoolController:
    import scipy.linalg  # noqa: F401  scipy's own OpenBLAS, loaded before the controller looks

    return ThreadpoolController()


def one_blas_thread() -> AbstractContextManager[Any]:
    """A context in which numpy's and scipy's OpenBLAS use one thread (threadpoolctl; ~30 us)."""
    return _controller().limit(limits=1, user_api="blas")
