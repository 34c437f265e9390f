"""Linear MPC with the quadratic objective eq:quad_cost (problem eq:prefMPC), solved by OSQP.

The QP (`prefmpc_mpc.qp`) is set up once per :class:`MPC`; a new theta only changes matrix
values (``Px``), and a tick only changes vectors (``q``, and ``l``/``u`` of the rows that depend
on x(t)). OSQP solves every tick, warm started from the previous plan shifted by one stage, in
chunks of PROBE_ITER iterations (the calls: `prefmpc_mpc.osqp_binding`); in the condensed QP
without state rows, after each chunk the exact active-set step (`prefmpc_mpc.active_set`) is
tried from OSQP's iterate, and OSQP goes on only if it does not certify.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from prefmpc_common.config import settings
from prefmpc_mpc.active_set import BoxQP
from prefmpc_mpc.osqp_binding import bind
from prefmpc_mpc.qp import QP
from prefmpc_mpc.theta import Theta

DEFAULT_HORIZON = 30
DEFAULT_EPS_ABS = 1e-7
DEFAULT_EPS_REL = 1e-7
DEFAULT_MAX_ITER = 500


@dataclass(frozen=True)
class MPCConfig:
    """The MPC node's settings; ``horizon`` is the learner's ``ALConfig.sizes.horizon`` too (one
    value for both, under /** in graph.yaml)."""

    horizon: int = DEFAULT_HORIZON
    max_iter: int = DEFAULT_MAX_ITER


MPC_SETTINGS = settings(
    MPCConfig,
    {
        "horizon": "prediction horizon N [steps]",
        "max_iter": "OSQP iterations per tick; then the best iterate (STATUS_MAX_ITER)",
    },
)
PROBE_ITER = 25
"""With the active-set step, OSQP runs in chunks of at most this many iterations (``max_iter`` in
total, equal to ``adaptive_rho_interval`` so that rho can adapt in every chunk); after each chunk
the active-set step starts from OSQP's iterate, and OSQP goes on (warm) only when that does not
certify. Cold starts on ill-conditioned learned thetas otherwise take hundreds of iterations.
A tick's first chunk checks termination after every iteration: warm started from the shifted
plan, OSQP typically meets eps after one. Later chunks (and a cold tick's first, see
COLD_CHECK) check at their end only, since a check costs more than an iteration (here 3.7 us
against 2.9 us for the iteration itself)."""
COLD_CHECK = PROBE_ITER
"""Termination check interval of the first chunk of a cold tick (the first of an episode: no
plan to start from). From zeros OSQP needs 25 or more iterations in 9 of 10 cold ticks, so
checks after every iteration cost 25 x 3.7 us for nothing; checked at the chunk's end only, the
iterates and the rho adaptation (at the chunk's last iteration) are the same, and a cold tick
that converges earlier stops at 25 instead, where the exact active-set step certifies the same
solution (every input and rho equal, bit for bit, over 2,148 cold episodes of random, learned
and ill-conditioned thetas; only the iteration count reported differs)."""

OSQP_SETTINGS: dict[str, Any] = {
    # Deterministic rho adaptation: every 25 iterations, not after a fraction of the setup *time*
    # (OSQP's default adaptive_rho_interval = 0 makes the iterates depend on timing).
    "adaptive_rho": True,
    "adaptive_rho_interval": PROBE_ITER,
    "check_termination": 5,
    "check_dualgap": False,
    "scaling": 10,
    "polishing": False,
    "warm_starting": True,
    "verbose": False,
}
"""OSQP settings shared by both formulations (overridable through ``MPC(osqp_settings=...)``)."""

FORMULATION_SETTINGS: dict[str, dict[str, Any]] = {
    # No over-relaxation for the warm-started condensed QP: measured on the oscillating masses,
    # alpha = 1.0 needs a median of 5 ADMM iterations per tick against 20 with OSQP's alpha = 1.6.
    "condensed": {"alpha": 1.0},
    # The sparse baseline keeps OSQP's default alpha = 1.6, which is faster for it (25 vs 45).
    "sparse": {},
}

_STATUS = osqp.SolverStatus
_SOLVED = int(_STATUS.OSQP_SOLVED)
# Statuses whose iterate is a usable (approximate) minimiser when it is finite.
_USABLE = frozenset(
    int(s)
    for s in (
        _STATUS.OSQP_SOLVED,
        _STATUS.OSQP_SOLVED_INACCURATE,
        _STATUS.OSQP_MAX_ITER_REACHED,
        _STATUS.OSQP_TIME_LIMIT_REACHED,
    )
)


class MPCSolution(NamedTuple):
    """Result of one MPC tick.

    Attributes:
        u: first input u_0^* (nu,), clipped exactly into U; the control law of eq:prefMPC.
        status: OSQP's status string ("solved", ...), or OSQP's status followed by
            " (fallback)" when u comes from the shifted previous plan or zeros.
        status_val: OSQP's integer status (1 = solved).
        iterations: ADMM iterations.
        solve_time: OSQP's own solve time in seconds.
        optimal: True iff OSQP reported "solved" and its solution was used.
        u_seq: the whole input plan (N, nu), clipped into U.
    """

    u: np.ndarray
    status: str
    status_val: int
    iterations: int
    solve_time: float
    optimal: bool
    u_seq: np.ndarray


class MPC:
    """MPC law x(t) -> u_0^*(t) of eq:prefMPC with the objective eq:quad_cost, theta = (Q, R, P).

    Build once, then ``set_theta`` to change the objective (values only, no new OSQP setup),
    ``reset()`` at the start of every closed-loop episode, and ``solve(x)`` / ``mpc(x)`` per tick.
    Ticks warm start OSQP from the previous solution shifted by one stage.

    Args:
        plant: a :class:`prefmpc_plant.LinearPlant` (anything with A, B, u_min, u_max, x_min,
            x_max). State bounds are imposed on x_1..x_{N-1} only where finite.
        theta: the initial objective; validated against (nx, nu).
        horizon: N.
        eps_abs, eps_rel: OSQP tolerances.
        max_iter: OSQP iteration limit.
        formulation: "condensed" (fast, default) or "sparse" (states as variables).
        osqp_settings: extra OSQP settings overriding :data:`OSQP_SETTINGS`. With the
            active-set step, OSQP's ``max_iter`` and ``check_termination`` are set per chunk
            (:data:`PROBE_ITER`); ``max_iter`` above is the budget of a tick.
        active_set: use the exact active-set step (condensed formulation without state rows
            only; see the module docstring). False: OSQP alone.
    """

    def __init__(
        self,
        plant: Any,
        theta: Theta,
        horizon: int = DEFAULT_HORIZON,
        *,
        eps_abs: float = DEFAULT_EPS_ABS,
        eps_rel: float = DEFAULT_EPS_REL,
        max_iter: int = DEFAULT_MAX_ITER,
        formulation: str = "condensed",
        osqp_settings: dict[str, Any] | None = None,
        active_set: bool = True,
    ) -> None:
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon}")
        self.plant = plant
        self.horizon = N = int(horizon)
        self.formulation = formulation
        self.qp = qp = QP(plant, N, formulation, osqp.constant("OSQP_INFTY"))
        self.nx, self.nu = nx, nu = qp.nx, qp.nu
        theta.validate(nx, nu)
        self.theta = theta
        self.n_variables = qp.n
        self.n_constraints = qp.m
        self._condensed = formulation == "condensed"
        self.active_set_step = bool(active_set) and self._condensed and not qp.has_state_rows
        self._box = BoxQP(N, nx, nu, qp.u_lo, qp.u_hi) if self._condensed else None

        self._settings = {
            **OSQP_SETTINGS,
            **FORMULATION_SETTINGS[formulation],
            "eps_abs": float(eps_abs),
            "eps_rel": float(eps_rel),
            "max_iter": int(max_iter),
            **(osqp_settings or {}),
        }
        self._rho0 = float(self._settings.get("rho", 0.1))
        P_values = self._hessian_values(theta)
        P = sp.csc_matrix((P_values, qp.P_indices, qp.P_indptr), shape=(qp.n, qp.n))
        self._solver = osqp.OSQP()
        self._solver.setup(P, qp.q, qp.A_csc, qp.l, qp.u, **self._settings)
        self._osqp = osqp_calls = bind(self._solver)
        # the per-tick calls, bound once (an attribute lookup less on each of ~5 per tick)
        self._update_vec, self._warm_start, self._run = (
            osqp_calls.update_vec, osqp_calls.warm_start, osqp_calls.run
        )  # fmt: skip
        self._useq_lo = qp.u_lo.reshape(N, nu)
        self._useq_hi = qp.u_hi.reshape(N, nu)
        # Per-tick buffers (OSQP copies vectors in, so they can be reused). _ws_x, _ws_y name
        # the next tick's warm start: these buffers, or views into the active-set step's output.
        self._ws_x_buf = self._ws_x = np.zeros(qp.n)
        self._ws_y_buf = self._ws_y = np.zeros(qp.m)
        self._zeros_n = np.zeros(qp.n)
        self._zeros_m = np.zeros(qp.m)
        self._state_buf = np.zeros(qp.m - qp.n) if self._condensed else None
        self._warm = False
        self._prev_useq: np.ndarray | None = None
        self._max_iter = int(self._settings["max_iter"])
        self._first_chunk = self._max_iter
        self._chunk: tuple[int, int] | None = None  # OSQP's (max_iter, check_termination) now
        if self.active_set_step:
            self._first_chunk = min(PROBE_ITER, self._max_iter)
            self._use_chunk(self._first_chunk, 1)

    def _hessian_values(self, theta: Theta) -> np.ndarray:
        """OSQP's P values for theta in the fixed CSC order; the active-set step's data too."""
        P_values, Pd, F2 = self.qp.hessian(theta)
        if self._box is not None:
            assert Pd is not None  # the condensed QP has Pd and F2
            assert F2 is not None
            self._box.load(Pd, F2)
        self._F2 = F2
        return P_values

    # ------------------------------------------------------------------ API
    @property
    def solver(self) -> osqp.OSQP:
        """The OSQP object (set up once in the constructor)."""
        return self._solver

    def set_theta(self, theta: Theta) -> None:
        """Use a new objective theta: validates it, then updates OSQP's P values only.

        Raises:
            InvalidThetaError: theta does not fit; the previous theta stays in use.
        """
        theta.validate(self.nx, self.nu)
        try:
            self._load_hessian(self._hessian_values(theta))
        except Exception:
            self._load_hessian(self._hessian_values(self.theta))  # back to the old theta
            raise
        self.theta = theta
        self.reset()

    def _load_hessian(self, P_values: np.ndarray) -> None:
        # q = 0 and the original A, l, u make OSQP's re-equilibration a function of theta only.
        qp = self.qp
        self._solver.update(q=self._zeros_n)
        self._solver.update(Px=P_values, Ax=qp.A_csc.data)
        self._solver.update(l=qp.l, u=qp.u)

    def reset(self) -> None:
        """Forget the warm start and restore the initial rho: the next episode is independent of
        what ran before."""
        self._warm = False
        if self._osqp.rho() != self._rho0:  # a refactorization of OSQP's KKT matrix (~30 us)
            self._solver.update_settings(rho=self._rho0)
        self._warm_start(self._zeros_n, self._zeros_m)
        self._prev_useq = None

    def _use_chunk(self, max_iter: int, check_termination: int) -> None:
        if self._chunk != (max_iter, check_termination):
            self._osqp.set_chunk(max_iter, check_termination)
            self._chunk = (max_iter, check_termination)

    def solve(self, x: np.ndarray) -> MPCSolution:
        """Solve eq:prefMPC for x_0 = x and return u_0^* with OSQP's status."""
        qp = self.qp
        if self._condensed:
            # OSQP solves every tick (warm started from the shifted plan); the active-set step
            # then only polishes its iterate to the exact minimiser (see `_active_set`).
            F2, state_buf = self._F2, self._state_buf
            assert F2 is not None  # both set for the condensed QP
            assert state_buf is not None
            np.dot(F2, x, out=qp.q)
            if qp.has_state_rows:
                np.dot(qp.Phi_x, x, out=state_buf)
                np.subtract(qp.x_lo, state_buf, out=qp.l_x)
                np.subtract(qp.x_hi, state_buf, out=qp.u_x)
                self._update_vec(qp.q, qp.l, qp.u)
            else:
                self._update_vec(qp.q, None, None)
        else:
            qp.l[: self.nx] = x
            qp.u[: self.nx] = x
            self._update_vec(None, qp.l, qp.u)
        if self._warm:
            self._warm_start(self._ws_x, self._ws_y)
            if self.active_set_step:
                self._use_chunk(self._first_chunk, 1)
        elif self.active_set_step:
            self._use_chunk(self._first_chunk, min(COLD_CHECK, self._first_chunk))
        info, z, y = self._run()
        status_val, iters, t = info.status_val, info.iter, info.solve_time
        if self.active_set_step:
            while status_val in _USABLE and math.isfinite(z @ z):
                # A checkpoint after every chunk while the budget lasts, and at "solved".
                remaining = self._max_iter - iters
                if status_val != _SOLVED and remaining <= 0:
                    break
                t0 = time.perf_counter()
                exact = self._active_set(x, z, y)
                t += time.perf_counter() - t0
                if exact:
                    return self._accept_exact(iters, t)
                if status_val == _SOLVED:
                    break
                # Not certified: OSQP goes on from its iterate.
                self._warm_start(z.copy(), y.copy())
                chunk = min(PROBE_ITER, remaining)
                self._use_chunk(chunk, chunk)
                info, z, y = self._run()
                status_val = info.status_val
                iters, t = iters + info.iter, t + info.solve_time
        status = info.status
        if status_val in _USABLE and math.isfinite(z @ z):
            return self._accept((z, y), status, status_val, iters, t)
        useq = self._fallback_plan()
        self._warm = False
        self._warm_start(self._zeros_n, self._zeros_m)
        return self._finish(useq, f"{status} (fallback)", status_val, iters, t, optimal=False)

    def _active_set(self, x: np.ndarray, z: np.ndarray, y: np.ndarray) -> bool:
        """The exact minimiser from OSQP's iterate (z, y) (`prefmpc_mpc.active_set.BoxQP`)."""
        assert self._box is not None  # active_set_step implies the condensed QP
        return self._box.solve(x, z, y)

    def _accept_exact(self, it: int, t: float) -> MPCSolution:
        """Use the active-set step's solution: its shifted views are the next warm start; the
        plan is a clipped copy."""
        box = self._box
        assert box is not None  # active_set_step implies the condensed QP
        self._ws_x, self._ws_y = box.ws_x, box.ws_y
        self._warm = True
        useq = np.minimum(box.U2, self._useq_hi)
        np.maximum(useq, self._useq_lo, out=useq)
        self._prev_useq = useq
        return MPCSolution(useq[0].copy(), "solved", _SOLVED, it, t, True, useq)

    def _accept(
        self, zy: tuple[np.ndarray, np.ndarray], status: str, status_val: int, it: int, t: float
    ) -> MPCSolution:
        """Use the primal-dual pair (z, y): warm start of the next tick, plan, solution."""
        z, y = zy
        self._ws_x, self._ws_y = self._ws_x_buf, self._ws_y_buf
        np.take(z, self.qp.shift_x, out=self._ws_x)
        np.take(y, self.qp.shift_y, out=self._ws_y)
        self._warm = True
        useq = z[self.qp.useq].reshape(self.horizon, self.nu)
        return self._finish(useq, status, status_val, it, t)

    def _finish(
        self,
        useq: np.ndarray,
        status: str,
        status_val: int,
        it: int,
        t: float,
        *,
        optimal: bool = True,
    ) -> MPCSolution:
        np.minimum(useq, self._useq_hi, out=useq)
        np.maximum(useq, self._useq_lo, out=useq)
        self._prev_useq = useq
        optimal = optimal and status_val == _SOLVED
        return MPCSolution(useq[0].copy(), status, status_val, it, t, optimal, useq)

    def _fallback_plan(self) -> np.ndarray:
        """The previous plan shifted by one stage (last input repeated), or zeros."""
        plan = np.zeros((self.horizon, self.nu))
        prev = self._prev_useq
        if prev is not None and np.isfinite(prev).all():
            plan[:-1] = prev[1:]
            plan[-1] = prev[-1]
        return plan

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The MPC state-feedback law u(t) = u_0^*(x(t))."""
        return self.solve(x).u
