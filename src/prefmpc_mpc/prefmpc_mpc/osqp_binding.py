"""The per-tick calls into OSQP, bound once per solver.

osqp 1.x's public ``OSQP.solve()`` copies every info field into a new namespace and its
``update()`` keeps a derivative cache; together that is ~10 us per tick, as much as 3 ADMM
iterations of the MPC's QP. The compiled solver object behind it (``OSQP._solver``, a private
attribute of osqp 1.x) has the same calls without that work, so when it is there its methods are
bound directly; otherwise (another osqp) the public API is bound, with the same results, slower.
This module is the only place that touches the private object.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import osqp


class Binding(NamedTuple):
    """What a tick calls: ``update_vec(q, l, u)`` (None = unchanged), ``warm_start(x, y)``,
    ``run() -> (info, x, y)``, ``set_chunk(max_iter, check_termination)``, and ``rho()``, the
    current rho (None when unknown)."""

    update_vec: Callable[[Any, Any, Any], None]
    warm_start: Callable[[np.ndarray, np.ndarray], None]
    run: Callable[[], tuple[Any, np.ndarray, np.ndarray]]
    set_chunk: Callable[[int, int], None]
    rho: Callable[[], float | None]
    private: bool
    """True when bound to the compiled object (``OSQP._solver``)."""


def bind(solver: osqp.OSQP) -> Binding:
    """The per-tick calls of a set-up `solver`."""
    core: Any = getattr(solver, "_solver", None)  # osqp's compiled object, untyped
    if all(hasattr(core, a) for a in ("update_data_vec", "warm_start", "solve", "info")):
        settings = solver.settings

        def set_chunk(max_iter: int, check_termination: int) -> None:
            settings.max_iter = max_iter
            settings.check_termination = check_termination
            core.update_settings(settings)

        def run() -> tuple[Any, np.ndarray, np.ndarray]:
            core.solve()
            solution = core.solution
            return core.info, solution.x, solution.y

        def rho() -> float:
            return core.get_settings().rho

        # update_data_vec is positional (q, l, u), None = unchanged
        return Binding(core.update_data_vec, core.warm_start, run, set_chunk, rho, True)

    def update_vec(q: Any, l: Any, u: Any) -> None:  # noqa: E741
        solver.update(**{k: v for k, v in (("q", q), ("l", l), ("u", u)) if v is not None})

    def warm_start(x: np.ndarray, y: np.ndarray) -> None:
        solver.warm_start(x=x, y=y)

    def public_run() -> tuple[Any, np.ndarray, np.ndarray]:
        result = solver.solve(raise_error=False)
        return result.info, result.x, result.y

    def public_chunk(max_iter: int, check_termination: int) -> None:
        solver.update_settings(max_iter=max_iter, check_termination=check_termination)

    return Binding(update_vec, warm_start, public_run, public_chunk, lambda: None, False)
