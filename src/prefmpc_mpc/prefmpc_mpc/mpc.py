"""Linear MPC with the quadratic objective eq:quad_cost (problem eq:prefMPC), solved by OSQP.

The QP is set up once per :class:`MPC`; a new theta only changes matrix values (``Px``), and a
tick only changes vectors (``q``, and ``l``/``u`` of the rows that depend on x(t)).

Two formulations of the same QP:

* ``"condensed"`` (default): the states are eliminated, X = Phi x0 + Gamma U, so the variables are
  U = (u_0, ..., u_{N-1}). Cost U' H U + 2 x0' F' U + const with H = Gamma' Qbar Gamma + Rbar and
  F = Gamma' Qbar Phi (Qbar = blkdiag(Q, ..., Q, P), Rbar = blkdiag(R, ..., R)). H is dense, so its
  upper triangle is a fixed sparsity pattern. Constraints: the identity box on U, plus the rows of
  Gamma of the bounded states x_1..x_{N-1} with bounds shifted by Phi x0 per tick.
* ``"sparse"``: states and inputs are variables with the dynamics as equality rows (the classical
  OSQP MPC example); kept as a cross-check and as the benchmark baseline.

Exact active-set step (condensed, input box only): the QP is then min U'HU + 2 x0'F'U on a box,
and a guess of its active set (which inputs sit on which bound) gives the minimiser by one dense
solve with H restricted to the free inputs. :meth:`MPC._active_set` runs a few primal-dual
active-set iterations from a guess; when the active set stops changing, the KKT conditions hold
exactly (free inputs inside the box, multipliers of the bounded ones of the right sign), so the
result is the QP solution to round-off, not an ADMM approximation. OSQP solves every tick
(warm started from the previous plan shifted by one stage, in chunks of PROBE_ITER iterations);
after each chunk the step is tried from OSQP's iterate, and OSQP goes on only if it does not
certify. Learned thetas with R ~ 1e-9 make H ill-conditioned (ADMM then needs hundreds of
iterations and still misses the solution by ~1e-3); the active-set step is immune.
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
from prefmpc_mpc.theta import Theta

FORMULATIONS = ("condensed", "sparse")

DEFAULT_HORIZON = 30
DEFAULT_EPS_ABS = 1e-7
DEFAULT_EPS_REL = 1e-7
DEFAULT_MAX_ITER = 500


@dataclass(frozen=True)
class MPCConfig:
    """The MPC node's settings; ``horizon`` is the learner's ``ALConfig.horizon`` too (one value
    for both, under /** in graph.yaml)."""

    horizon: int = DEFAULT_HORIZON
    max_iter: int = DEFAULT_MAX_ITER


MPC_SETTINGS = settings(
    MPCConfig,
    {
        "horizon": "prediction horizon N [steps]",
        "max_iter": "OSQP iterations per tick; then the best iterate (STATUS_MAX_ITER)",
    },
)
ACTIVE_SET_MAX_ITER = 8
"""Primal-dual active-set iterations tried from a guess before falling back to OSQP."""
MAX_REGIONS = 1024
"""Active sets whose affine solution is cached per theta (then the cache starts afresh)."""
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


def prediction_matrices(
    A: np.ndarray, B: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Phi ((N+1) nx, nx) and Gamma ((N+1) nx, N nu) with (x_0, ..., x_N) = Phi x_0 + Gamma U."""
    nx, nu = B.shape
    N = horizon
    Phi = np.empty(((N + 1) * nx, nx))
    Gamma = np.zeros(((N + 1) * nx, N * nu))
    Phi[:nx] = np.eye(nx)
    for k in range(N):
        rows, prev = slice((k + 1) * nx, (k + 2) * nx), slice(k * nx, (k + 1) * nx)
        Phi[rows] = A @ Phi[prev]
        Gamma[rows] = A @ Gamma[prev]
        Gamma[rows, k * nu : (k + 1) * nu] = B
    return Phi, Gamma


def _upper_pattern(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """CSC (indices, indptr) of the upper triangle of ``mask`` and the (rows, cols) in CSC order."""
    mask = np.triu(mask)
    cols, rows = np.nonzero(mask.T)  # sorted by column, then row: CSC order
    indptr = np.zeros(mask.shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=mask.shape[1]), out=indptr[1:])
    return rows, indptr, rows, cols


def _shift_index(segments: list[tuple[int, int, int]], size: int) -> np.ndarray:
    """Index map for a one-stage shift: each (start, block, count) segment moves one block left
    and repeats its last block; entries outside the segments stay in place."""
    idx = np.arange(size)
    for start, block, count in segments:
        if count > 1:
            seg = slice(start, start + (count - 1) * block)
            idx[seg] = np.arange(start + block, start + count * block)
    return idx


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
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon}")
        self.plant = plant
        self.horizon = N = int(horizon)
        self.formulation = formulation
        self.nx, self.nu = nx, nu = plant.B.shape
        A = np.asarray(plant.A, dtype=np.float64)
        B = np.asarray(plant.B, dtype=np.float64)
        theta.validate(nx, nu)
        self.theta = theta

        self._u_lo = np.tile(np.asarray(plant.u_min, dtype=np.float64), N)
        self._u_hi = np.tile(np.asarray(plant.u_max, dtype=np.float64), N)
        x_lo = np.asarray(plant.x_min, dtype=np.float64)
        x_hi = np.asarray(plant.x_max, dtype=np.float64)
        bounded = np.flatnonzero(np.isfinite(x_lo) | np.isfinite(x_hi)) if N > 1 else []
        self._bounded_states = np.asarray(bounded, dtype=np.int64)
        nbx = self._bounded_states.size
        inf = osqp.constant("OSQP_INFTY")
        self._x_lo = np.tile(np.maximum(x_lo[self._bounded_states], -inf), N - 1)
        self._x_hi = np.tile(np.minimum(x_hi[self._bounded_states], inf), N - 1)

        self._Phi, self._Gamma = prediction_matrices(A, B, N)
        if formulation == "condensed":
            self._setup_condensed(nbx)
        else:
            self._setup_sparse(A, B, nbx)
        self.n_variables = self._n
        self.n_constraints = self._m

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
        P = sp.csc_matrix((P_values, self._P_indices, self._P_indptr), shape=(self._n, self._n))
        self._solver = osqp.OSQP()
        self._solver.setup(P, self._q, self._A_csc, self._l, self._u, **self._settings)
        self._bind_solver()
        self._condensed = formulation == "condensed"
        self._useq_lo = self._u_lo.reshape(N, nu)
        self._useq_hi = self._u_hi.reshape(N, nu)
        # Per-tick buffers (OSQP copies vectors in, so they can be reused). _ws_x, _ws_y name
        # the next tick's warm start: these buffers, or views into the active-set step's output.
        self._ws_x_buf = self._ws_x = np.zeros(self._n)
        self._ws_y_buf = self._ws_y = np.zeros(self._m)
        self._zeros_n = np.zeros(self._n)
        self._zeros_m = np.zeros(self._m)
        self._warm = False
        self._prev_useq: np.ndarray | None = None
        self.active_set_step = bool(active_set) and self._condensed and not self._has_state_rows
        self._max_iter = int(self._settings["max_iter"])
        self._first_chunk = self._max_iter
        self._chunk: tuple[int, int] | None = None  # OSQP's (max_iter, check_termination) now
        if self.active_set_step:
            self._first_chunk = min(PROBE_ITER, self._max_iter)
            self._use_chunk(self._first_chunk, 1)

    # ------------------------------------------------------------------ setup
    def _bind_solver(self) -> None:
        """Bind the per-tick OSQP calls.

        osqp 1.x's ``OSQP.solve()`` copies every info field into a new namespace and ``update()``
        keeps a derivative cache; together that is ~10 us per tick, as much as 3 ADMM iterations.
        When the compiled solver object is reachable (``OSQP._solver``, osqp 1.x) its methods are
        called directly; otherwise the public API is used (same results, slower).
        """
        core = getattr(self._solver, "_solver", None)
        if all(hasattr(core, a) for a in ("update_data_vec", "warm_start", "solve", "info")):
            self._update_vec = core.update_data_vec  # positional (q, l, u), None = unchanged
            self._warm_start = core.warm_start
            self._rho = lambda: core.get_settings().rho
            settings = self._solver.settings

            def set_chunk(max_iter: int, check_termination: int) -> None:
                settings.max_iter = max_iter
                settings.check_termination = check_termination
                core.update_settings(settings)

            def run() -> tuple[Any, np.ndarray, np.ndarray]:
                core.solve()
                solution = core.solution
                return core.info, solution.x, solution.y

        else:
            public = self._solver

            def update_vec(q: Any, l: Any, u: Any) -> None:  # noqa: E741
                public.update(**{k: v for k, v in (("q", q), ("l", l), ("u", u)) if v is not None})

            def warm_start(x: np.ndarray, y: np.ndarray) -> None:
                public.warm_start(x=x, y=y)

            def run() -> tuple[Any, np.ndarray, np.ndarray]:
                result = public.solve(raise_error=False)
                return result.info, result.x, result.y

            def set_chunk(max_iter: int, check_termination: int) -> None:
                public.update_settings(max_iter=max_iter, check_termination=check_termination)

            self._update_vec = update_vec
            self._warm_start = warm_start
            self._rho = lambda: None  # unknown: reset() always restores rho
        self._run = run
        self._set_chunk = set_chunk

    def _setup_condensed(self, nbx: int) -> None:
        N, nx, nu = self.horizon, self.nx, self.nu
        n = N * nu
        rows = (np.arange(1, N)[:, None] * nx + self._bounded_states[None, :]).ravel()
        G_x = self._Gamma[rows]  # rows of bounded states x_1..x_{N-1}
        self._Phi_x = np.ascontiguousarray(self._Phi[rows])
        self._A_csc = sp.csc_matrix(sp.vstack([sp.identity(n), sp.csc_matrix(G_x)]))
        self._n, self._m = n, n + rows.size
        self._useq_slice = slice(0, n)
        self._P_indices, self._P_indptr, self._P_rows, self._P_cols = _upper_pattern(
            np.ones((n, n), dtype=bool)
        )
        self._q = np.zeros(n)
        self._l = np.concatenate([self._u_lo, self._x_lo])
        self._u = np.concatenate([self._u_hi, self._x_hi])
        self._F2 = np.zeros((n, nx))  # 2 Gamma' Qbar Phi, so q = F2 x0
        self._state_buf = np.zeros(rows.size)
        self._has_state_rows = rows.size > 0
        self._Pd = np.zeros((n, n))  # OSQP's P = 2H, dense and exactly symmetric
        self._regions: dict[bytes, np.ndarray] = {}
        self._Pd_diag = np.ones(n)
        self._x1 = np.ones(nx + 1)  # (x, 1): one product gives (U, y) of a region
        self._as_buf = np.zeros(n)
        # A region's rows give (U, u_{N-1}, y, y_{N-1}) in one product, so that the warm start
        # shifted by one stage (the last stage repeated) is a view: _as_out[nu : n + nu] and
        # _as_out[n + 2 nu :].
        self._as_out = np.zeros(2 * (n + nu))
        self._as_U = self._as_out[:n]
        self._as_y = self._as_out[n + nu : 2 * n + nu]
        self._as_U2 = self._as_U.reshape(N, nu)
        self._as_ws_x = self._as_out[nu : n + nu]
        self._as_ws_y = self._as_out[n + 2 * nu :]
        self._row_order = np.concatenate(
            [np.arange(n), np.arange(n - nu, n), n + np.arange(n), n + np.arange(n - nu, n)]
        )
        self._key_buf = np.zeros(2 * n, dtype=bool)  # (t > c_hi, t < c_lo): an active set
        self._key_hi = self._key_buf[:n]
        self._key_lo = self._key_buf[n:]
        self._l_x = self._l[n:]  # views: the state rows' bounds are rewritten per tick
        self._u_x = self._u[n:]
        self._shift_x = _shift_index([(0, nu, N)], n)
        self._shift_y = _shift_index([(0, nu, N), (n, nbx, N - 1)], self._m)

    def _setup_sparse(self, A: np.ndarray, B: np.ndarray, nbx: int) -> None:
        N, nx, nu = self.horizon, self.nx, self.nu
        n_x, n_u = (N + 1) * nx, N * nu
        n = n_x + n_u
        eq = sp.lil_matrix((n_x, n))
        eq[:nx, :nx] = np.eye(nx)
        for k in range(N):
            r = slice((k + 1) * nx, (k + 2) * nx)
            eq[r, (k + 1) * nx : (k + 2) * nx] = np.eye(nx)
            eq[r, k * nx : (k + 1) * nx] = -A
            eq[r, n_x + k * nu : n_x + (k + 1) * nu] = -B
        u_rows = sp.hstack([sp.csc_matrix((n_u, n_x)), sp.identity(n_u)])
        sel = (np.arange(1, N)[:, None] * nx + self._bounded_states[None, :]).ravel()
        x_rows = sp.csc_matrix((np.ones(sel.size), (np.arange(sel.size), sel)), shape=(sel.size, n))
        self._A_csc = sp.csc_matrix(sp.vstack([eq.tocsc(), u_rows, x_rows]))
        self._n, self._m = n, n_x + n_u + sel.size
        self._useq_slice = slice(n_x, n)
        self._F2 = None  # the gradient is zero: x(t) enters through l, u
        mask = np.zeros((n, n), dtype=bool)
        for k in range(N + 1):
            mask[k * nx : (k + 1) * nx, k * nx : (k + 1) * nx] = True
        for k in range(N):
            mask[n_x + k * nu : n_x + (k + 1) * nu, n_x + k * nu : n_x + (k + 1) * nu] = True
        self._P_indices, self._P_indptr, self._P_rows, self._P_cols = _upper_pattern(mask)
        self._q = np.zeros(n)
        self._l = np.concatenate([np.zeros(n_x), self._u_lo, self._x_lo])
        self._u = np.concatenate([np.zeros(n_x), self._u_hi, self._x_hi])
        self._shift_x = _shift_index([(0, nx, N + 1), (n_x, nu, N)], n)
        self._shift_y = _shift_index([(nx, nx, N), (n_x, nu, N), (n_x + n_u, nbx, N - 1)], self._m)

    def _hessian_values(self, theta: Theta) -> np.ndarray:
        """OSQP's P (twice the Hessian of eq:quad_cost) in the fixed CSC order; sets F2."""
        Q, R, P = theta.symmetrized()
        N, nx, nu = self.horizon, self.nx, self.nu
        if self.formulation == "condensed":
            G3 = self._Gamma.reshape(N + 1, nx, -1)
            Phi3 = self._Phi.reshape(N + 1, nx, nx)
            QG = np.concatenate([Q @ G3[:N], (P @ G3[N])[None]]).reshape((N + 1) * nx, -1)
            QPhi = np.concatenate([Q @ Phi3[:N], (P @ Phi3[N])[None]]).reshape(-1, nx)
            H = self._Gamma.T @ QG
            Hb = H.reshape(N, nu, N, nu)
            k = np.arange(N)
            Hb[k, :, k, :] += R
            H = 0.5 * (H + H.T)  # exactly symmetric
            self._F2 = np.ascontiguousarray(2.0 * (self._Gamma.T @ QPhi))
            self._Pd = 2.0 * H
            self._Pd_diag = np.diag(self._Pd).copy()
            self._c_hi = self._Pd_diag * self._u_hi
            self._c_lo = self._Pd_diag * self._u_lo
            self._regions = {}
        else:
            H = sp.block_diag([Q] * N + [P] + [R] * N).toarray()
        return 2.0 * H[self._P_rows, self._P_cols]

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
        self._solver.update(q=self._zeros_n)
        self._solver.update(Px=P_values, Ax=self._A_csc.data)
        self._solver.update(l=self._l, u=self._u)

    def reset(self) -> None:
        """Forget the warm start and restore the initial rho: the next episode is independent of
        what ran before."""
        self._warm = False
        if self._rho() != self._rho0:  # a refactorization of OSQP's KKT matrix (~30 us)
            self._solver.update_settings(rho=self._rho0)
        self._warm_start(self._zeros_n, self._zeros_m)
        self._prev_useq = None

    def _use_chunk(self, max_iter: int, check_termination: int) -> None:
        if self._chunk != (max_iter, check_termination):
            self._set_chunk(max_iter, check_termination)
            self._chunk = (max_iter, check_termination)

    def solve(self, x: np.ndarray) -> MPCSolution:
        """Solve eq:prefMPC for x_0 = x and return u_0^* with OSQP's status."""
        if self._condensed:
            # OSQP solves every tick (warm started from the shifted plan); the active-set step
            # then only polishes its iterate to the exact minimiser (see `_active_set`).
            np.dot(self._F2, x, out=self._q)
            if self._has_state_rows:
                np.dot(self._Phi_x, x, out=self._state_buf)
                np.subtract(self._x_lo, self._state_buf, out=self._l_x)
                np.subtract(self._x_hi, self._state_buf, out=self._u_x)
                self._update_vec(self._q, self._l, self._u)
            else:
                self._update_vec(self._q, None, None)
        else:
            self._l[: self.nx] = x
            self._u[: self.nx] = x
            self._update_vec(None, self._l, self._u)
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

    def _accept_exact(self, it: int, t: float) -> MPCSolution:
        """Use the active-set step's solution (in ``_as_out``): its shifted views are the next
        warm start; the plan is a clipped copy."""
        self._ws_x, self._ws_y = self._as_ws_x, self._as_ws_y
        self._warm = True
        useq = np.minimum(self._as_U2, self._useq_hi)
        np.maximum(useq, self._useq_lo, out=useq)
        self._prev_useq = useq
        return MPCSolution(useq[0].copy(), "solved", _SOLVED, it, t, True, useq)

    def _accept(
        self, zy: tuple[np.ndarray, np.ndarray], status: str, status_val: int, it: int, t: float
    ) -> MPCSolution:
        """Use the primal-dual pair (z, y): warm start of the next tick, plan, solution."""
        z, y = zy
        self._ws_x, self._ws_y = self._ws_x_buf, self._ws_y_buf
        np.take(z, self._shift_x, out=self._ws_x)
        np.take(y, self._shift_y, out=self._ws_y)
        self._warm = True
        useq = z[self._useq_slice].reshape(self.horizon, self.nu)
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

    def _active_set(self, x: np.ndarray, z: np.ndarray, y: np.ndarray) -> bool:
        """Exact minimiser of 0.5 U'PU + q'U (q = F2 x) on the input box from the guess (z, y):
        True with (U, y) in ``_as_out``, or False.

        Primal-dual active-set iterations (Hintermueller, Ito, Kunisch 2002): with OSQP's sign
        convention (P U + q + y = 0, y >= 0 on an upper bound, y <= 0 on a lower one) the upper
        set is {y + c (U - u_max) > 0}, the lower set {y + c (U - u_min) < 0}; U is fixed on
        them, solved for on the free inputs, and y recomputed. An unchanged set is a KKT point,
        hence the exact solution; False after ACTIVE_SET_MAX_ITER changes or a singular solve.
        For a given set, U and y are affine in x (:meth:`_region`, cached per theta).
        """
        self._x1[:-1] = x
        key = self._key(z, y)
        out = self._as_out
        for _ in range(ACTIVE_SET_MAX_ITER):
            Mb = self._regions.get(key)
            if Mb is None:
                Mb = self._region(key)
                if Mb is None:
                    return False
            np.dot(Mb, self._x1, out=out)
            new = self._key(self._as_U, self._as_y)
            if new == key:
                return math.isfinite(out @ out)
            key = new
        return False

    def _key(self, U: np.ndarray, y: np.ndarray) -> bytes:
        """Active set of (U, y) as bytes: (t > c_hi, t < c_lo) with t = y + c U, i.e. the upper
        set {y + c (U - u_max) > 0} then the lower set {y + c (U - u_min) < 0} (never both:
        c > 0 and u_min < u_max)."""
        t = self._as_buf
        np.multiply(self._Pd_diag, U, out=t)
        np.add(t, y, out=t)
        np.greater(t, self._c_hi, out=self._key_hi)
        np.less(t, self._c_lo, out=self._key_lo)
        return self._key_buf.tobytes()

    def _side(self, key: bytes) -> np.ndarray:
        """The active set ``key`` as int8: +1 upper bound, -1 lower bound, 0 free."""
        both = np.frombuffer(key, dtype=np.int8)
        return both[: self._n] - both[self._n :]

    def _region(self, key: bytes) -> np.ndarray | None:
        """The rows of (U, u_{N-1}, y, y_{N-1}) = [M | b] (x, 1) for the active set ``key``
        (see :meth:`_key`): one solve with P restricted to the free inputs."""
        n, nx = self._n, self.nx
        side = self._side(key)
        free = np.flatnonzero(side == 0)  # integer indices: take() copies faster than masks
        fixed = np.flatnonzero(side)
        Mb = np.zeros((2 * n, nx + 1))
        M, b = Mb[:, :nx], Mb[:, nx]
        G, h = M[:n], b[:n]  # U = G x + h
        h[:] = np.where(side > 0, self._u_hi, np.where(side < 0, self._u_lo, 0.0))
        if free.size:
            P_free = self._Pd.take(free, axis=0)
            rhs = np.empty((free.size, nx + 1))
            rhs[:, :-1] = self._F2.take(free, axis=0)
            rhs[:, -1] = P_free.take(fixed, axis=1) @ h.take(fixed)
            try:
                sol = np.linalg.solve(P_free.take(free, axis=1), -rhs)
            except np.linalg.LinAlgError:
                return None
            G[free] = sol[:, :-1]
            h[free] = sol[:, -1]
        M[n:] = -(self._Pd @ G + self._F2)  # y = -(P U + q), zero on the free inputs
        b[n:] = -(self._Pd @ h)
        Mb[n + free] = 0.0
        Mb = np.ascontiguousarray(Mb[self._row_order])
        if len(self._regions) >= MAX_REGIONS:
            self._regions.clear()
        self._regions[key] = Mb
        return Mb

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
