"""The exact solution of the condensed MPC's box QP by primal-dual active-set iterations.

Without state rows the condensed QP is min 0.5 U'PU + (F2 x)'U on the input box, and a guess of
its active set (which inputs sit on which bound) gives the minimiser by one dense solve with P
restricted to the free inputs. When the active set stops changing, the KKT conditions hold
exactly (free inputs inside the box, multipliers of the bounded ones of the right sign), so the
result is the QP's solution to round-off, not an ADMM approximation: learned thetas with
R ~ 1e-9 make P ill-conditioned (ADMM then needs hundreds of iterations and still misses the
solution by ~1e-3); the active-set step is immune. For a given set, U and y are affine in x, so
each set's law is solved once per theta and cached (a region).
"""

from __future__ import annotations

import math

import numpy as np

ACTIVE_SET_MAX_ITER = 8
"""Primal-dual active-set iterations tried from a guess before giving up."""
MAX_REGIONS = 8192
"""Active sets whose affine solution is cached per theta (then the cache starts afresh): at
most 2 N nu (nx + 1) doubles each, 52 MiB for the default plant. Learned thetas with R -> 0
meet new sets on most ticks; the per-step re-simulation of the batch's fallbacks of seed 4
solved 105,117 sets with 1,024 cached, 64,278 with 8,192 (a set's law is a function of the set,
so the cache changes no result)."""


class BoxQP:
    """min 0.5 U'PU + q'U, q = F2 x, on the box [u_lo, u_hi] (N stages of nu inputs), solved
    exactly from a guess (U, y) with OSQP's sign convention (P U + q + y = 0, y >= 0 on an
    upper bound, y <= 0 on a lower one).

    After a successful `solve`, ``U2`` is the plan (N, nu), and ``ws_x``, ``ws_y`` are the
    primal and dual solution shifted by one stage (the last repeated): views, the next tick's
    warm start.
    """

    def __init__(self, horizon: int, nx: int, nu: int, u_lo: np.ndarray, u_hi: np.ndarray):
        N = horizon
        self.n = n = N * nu
        self.nx = nx
        self.u_lo, self.u_hi = u_lo, u_hi
        self.P = np.zeros((n, n))  # dense and exactly symmetric
        self.F2 = np.zeros((n, nx))
        self.P_diag = np.ones(n)
        self.regions: dict[bytes, np.ndarray] = {}
        self._x1 = np.ones(nx + 1)  # (x, 1): one product gives (U, y) of a region
        self._buf = np.zeros(n)
        # A region's rows give (U, u_{N-1}, y, y_{N-1}) in one product, so that the solution
        # shifted by one stage (the last stage repeated) is a view: out[nu : n + nu] and
        # out[n + 2 nu :].
        self.out = np.zeros(2 * (n + nu))
        self.U = self.out[:n]
        self.y = self.out[n + nu : 2 * n + nu]
        self.U2 = self.U.reshape(N, nu)
        self.ws_x = self.out[nu : n + nu]
        self.ws_y = self.out[n + 2 * nu :]
        self._row_order = np.concatenate(
            [np.arange(n), np.arange(n - nu, n), n + np.arange(n), n + np.arange(n - nu, n)]
        )
        self._key_buf = np.zeros(2 * n, dtype=bool)  # (t > c_hi, t < c_lo): an active set
        self._key_hi = self._key_buf[:n]
        self._key_lo = self._key_buf[n:]

    def load(self, P: np.ndarray, F2: np.ndarray) -> None:
        """Use the QP data of a new theta (`prefmpc_mpc.qp.condensed_qp`); empties the cache."""
        self.P, self.F2 = P, F2
        self.P_diag = np.diag(P).copy()
        self._c_hi = self.P_diag * self.u_hi
        self._c_lo = self.P_diag * self.u_lo
        self.regions = {}

    def solve(self, x: np.ndarray, z: np.ndarray, y: np.ndarray) -> bool:
        """The exact minimiser for x from the guess (z, y): True with (U, y) in ``out``, or
        False after ACTIVE_SET_MAX_ITER changes of the set or a singular solve.

        Primal-dual active-set iterations (Hintermueller, Ito, Kunisch 2002): the upper set is
        {y + c (U - u_max) > 0}, the lower set {y + c (U - u_min) < 0}; U is fixed on them,
        solved for on the free inputs, and y recomputed. An unchanged set is a KKT point, hence
        the exact solution.
        """
        self._x1[:-1] = x
        key = self._key(z, y)
        out = self.out
        for _ in range(ACTIVE_SET_MAX_ITER):
            Mb = self.regions.get(key)
            if Mb is None:
                Mb = self._region(key)
                if Mb is None:
                    return False
            np.dot(Mb, self._x1, out=out)
            new = self._key(self.U, self.y)
            if new == key:
                return math.isfinite(out @ out)
            key = new
        return False

    def _key(self, U: np.ndarray, y: np.ndarray) -> bytes:
        """Active set of (U, y) as bytes: (t > c_hi, t < c_lo) with t = y + c U, i.e. the upper
        set {y + c (U - u_max) > 0} then the lower set {y + c (U - u_min) < 0} (never both:
        c > 0 and u_min < u_max)."""
        t = self._buf
        np.multiply(self.P_diag, U, out=t)
        np.add(t, y, out=t)
        np.greater(t, self._c_hi, out=self._key_hi)
        np.less(t, self._c_lo, out=self._key_lo)
        return self._key_buf.tobytes()

    def _side(self, key: bytes) -> np.ndarray:
        """The active set ``key`` as int8: +1 upper bound, -1 lower bound, 0 free."""
        both = np.frombuffer(key, dtype=np.int8)
        return both[: self.n] - both[self.n :]

    def _region(self, key: bytes) -> np.ndarray | None:
        """The rows of (U, u_{N-1}, y, y_{N-1}) = [M | b] (x, 1) for the active set ``key``
        (see :meth:`_key`): one solve with P restricted to the free inputs."""
        n, nx = self.n, self.nx
        side = self._side(key)
        free = np.flatnonzero(side == 0)  # integer indices: take() copies faster than masks
        fixed = np.flatnonzero(side)
        Mb = np.zeros((2 * n, nx + 1))
        M, b = Mb[:, :nx], Mb[:, nx]
        G, h = M[:n], b[:n]  # U = G x + h
        h[:] = np.where(side > 0, self.u_hi, np.where(side < 0, self.u_lo, 0.0))
        if free.size:
            P_free = self.P.take(free, axis=0)
            rhs = np.empty((free.size, nx + 1))
            rhs[:, :-1] = self.F2.take(free, axis=0)
            rhs[:, -1] = P_free.take(fixed, axis=1) @ h.take(fixed)
            try:
                sol = np.linalg.solve(P_free.take(free, axis=1), -rhs)
            except np.linalg.LinAlgError:
                return None
            G[free] = sol[:, :-1]
            h[free] = sol[:, -1]
        M[n:] = -(self.P @ G + self.F2)  # y = -(P U + q), zero on the free inputs
        b[n:] = -(self.P @ h)
        Mb[n + free] = 0.0
        Mb = np.ascontiguousarray(Mb[self._row_order])
        if len(self.regions) >= MAX_REGIONS:
            self.regions.clear()
        self.regions[key] = Mb
        return Mb
