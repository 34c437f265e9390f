"""The MPC's quadratic program and its data (problem eq:prefMPC with the objective eq:quad_cost).

Two formulations of the same QP, each with a structure fixed once (sparsity, bounds, the index
maps of a one-stage shift) and values that depend on theta only through the Hessian:

* ``"condensed"``: the states are eliminated, X = Phi x0 + Gamma U, so the variables are
  U = (u_0, ..., u_{N-1}). Cost U' H U + 2 x0' F' U + const with H = Gamma' Qbar Gamma + Rbar and
  F = Gamma' Qbar Phi (Qbar = blkdiag(Q, ..., Q, P), Rbar = blkdiag(R, ..., R)). H is dense, so
  its upper triangle is a fixed sparsity pattern. Constraints: the identity box on U, plus the
  rows of Gamma of the bounded states x_1..x_{N-1} with bounds shifted by Phi x0 per tick.
* ``"sparse"``: states and inputs are variables with the dynamics as equality rows (the
  classical OSQP MPC example); kept as a cross-check and as the benchmark baseline.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from prefmpc_mpc.theta import Theta

FORMULATIONS = ("condensed", "sparse")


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


def condensed_qp(
    Phi: np.ndarray, Gamma: np.ndarray, theta: Theta, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """(P, F2) of the condensed QP 0.5 U'PU + (F2 x)'U: P = 2H (dense, exactly symmetric),
    F2 = 2 Gamma' Qbar Phi. The one computation of the per-step MPC and the batch, so their QP
    data and the solves of each active set are bit-identical."""
    Q, R, P = theta.symmetrized()
    N = horizon
    nx = Phi.shape[1]
    nu = Gamma.shape[1] // N
    G3 = Gamma.reshape(N + 1, nx, -1)
    Phi3 = Phi.reshape(N + 1, nx, nx)
    QG = np.concatenate([Q @ G3[:N], (P @ G3[N])[None]]).reshape((N + 1) * nx, -1)
    QPhi = np.concatenate([Q @ Phi3[:N], (P @ Phi3[N])[None]]).reshape(-1, nx)
    H = Gamma.T @ QG
    Hb = H.reshape(N, nu, N, nu)
    k = np.arange(N)
    Hb[k, :, k, :] += R
    H = 0.5 * (H + H.T)
    F2 = np.ascontiguousarray(2.0 * (Gamma.T @ QPhi))
    return 2.0 * H, F2


def upper_pattern(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """CSC (indices, indptr) of the upper triangle of ``mask`` and the (rows, cols) in CSC order."""
    mask = np.triu(mask)
    cols, rows = np.nonzero(mask.T)  # sorted by column, then row: CSC order
    indptr = np.zeros(mask.shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=mask.shape[1]), out=indptr[1:])
    return rows, indptr, rows, cols


def shift_index(segments: list[tuple[int, int, int]], size: int) -> np.ndarray:
    """Index map for a one-stage shift: each (start, block, count) segment moves one block left
    and repeats its last block; entries outside the segments stay in place."""
    idx = np.arange(size)
    for start, block, count in segments:
        if count > 1:
            seg = slice(start, start + (count - 1) * block)
            idx[seg] = np.arange(start + block, start + count * block)
    return idx


class QP:
    """The QP of one plant and horizon in one formulation: OSQP's data (``A_csc``, ``l``,
    ``u``, ``q``; P's fixed pattern ``P_indices``/``P_indptr``), ``n`` variables, ``m``
    constraints, the shift maps of a warm start, and `hessian` for a theta's P values.

    Args:
        plant: anything with A, B, u_min, u_max, x_min, x_max; state bounds are imposed on
            x_1..x_{N-1} only where finite.
        horizon: N.
        formulation: "condensed" or "sparse".
        infinity: the solver's infinity (bounds beyond it are clipped to it).
    """

    def __init__(self, plant: Any, horizon: int, formulation: str, infinity: float) -> None:
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        self.horizon = N = horizon
        self.formulation = formulation
        self.nx, self.nu = plant.B.shape
        A = np.asarray(plant.A, dtype=np.float64)
        B = np.asarray(plant.B, dtype=np.float64)
        self.u_lo = np.tile(np.asarray(plant.u_min, dtype=np.float64), N)
        self.u_hi = np.tile(np.asarray(plant.u_max, dtype=np.float64), N)
        x_lo = np.asarray(plant.x_min, dtype=np.float64)
        x_hi = np.asarray(plant.x_max, dtype=np.float64)
        bounded: np.ndarray | list[int] = []
        if N > 1:
            bounded = np.flatnonzero(np.isfinite(x_lo) | np.isfinite(x_hi))
        self.bounded_states = np.asarray(bounded, dtype=np.int64)
        self.x_lo = np.tile(np.maximum(x_lo[self.bounded_states], -infinity), N - 1)
        self.x_hi = np.tile(np.minimum(x_hi[self.bounded_states], infinity), N - 1)
        self.Phi, self.Gamma = prediction_matrices(A, B, N)
        if formulation == "condensed":
            self._condensed()
        else:
            self._sparse(A, B)

    def _condensed(self) -> None:
        N, nx, nu = self.horizon, self.nx, self.nu
        n = N * nu
        rows = (np.arange(1, N)[:, None] * nx + self.bounded_states[None, :]).ravel()
        self.Phi_x = np.ascontiguousarray(self.Phi[rows])  # rows of bounded x_1..x_{N-1}
        G_x = self.Gamma[rows]
        self.A_csc = sp.csc_matrix(sp.vstack([sp.identity(n), sp.csc_matrix(G_x)]))
        self.n, self.m = n, n + rows.size
        self.useq = slice(0, n)
        self.has_state_rows = rows.size > 0
        pattern = upper_pattern(np.ones((n, n), dtype=bool))
        self.P_indices, self.P_indptr, self.P_rows, self.P_cols = pattern
        self.q = np.zeros(n)
        self.l = np.concatenate([self.u_lo, self.x_lo])
        self.u = np.concatenate([self.u_hi, self.x_hi])
        self.l_x, self.u_x = self.l[n:], self.u[n:]  # views: the state rows' bounds, per tick
        nbx = self.bounded_states.size
        self.shift_x = shift_index([(0, nu, N)], n)
        self.shift_y = shift_index([(0, nu, N), (n, nbx, N - 1)], self.m)

    def _sparse(self, A: np.ndarray, B: np.ndarray) -> None:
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
        sel = (np.arange(1, N)[:, None] * nx + self.bounded_states[None, :]).ravel()
        x_rows = sp.csc_matrix((np.ones(sel.size), (np.arange(sel.size), sel)), shape=(sel.size, n))
        self.A_csc = sp.csc_matrix(sp.vstack([eq.tocsc(), u_rows, x_rows]))
        self.n, self.m = n, n_x + n_u + sel.size
        self.useq = slice(n_x, n)
        self.has_state_rows = sel.size > 0
        mask = np.zeros((n, n), dtype=bool)
        for k in range(N + 1):
            mask[k * nx : (k + 1) * nx, k * nx : (k + 1) * nx] = True
        for k in range(N):
            mask[n_x + k * nu : n_x + (k + 1) * nu, n_x + k * nu : n_x + (k + 1) * nu] = True
        self.P_indices, self.P_indptr, self.P_rows, self.P_cols = upper_pattern(mask)
        self.q = np.zeros(n)
        self.l = np.concatenate([np.zeros(n_x), self.u_lo, self.x_lo])
        self.u = np.concatenate([np.zeros(n_x), self.u_hi, self.x_hi])
        nbx = self.bounded_states.size
        self.shift_x = shift_index([(0, nx, N + 1), (n_x, nu, N)], n)
        self.shift_y = shift_index([(nx, nx, N), (n_x, nu, N), (n_x + n_u, nbx, N - 1)], self.m)

    def hessian(self, theta: Theta) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """OSQP's P values (twice the Hessian of eq:quad_cost) in the fixed CSC order, and for
        the condensed QP its dense P and F2 (q = F2 x0); None, None for the sparse one (x0
        enters through l, u)."""
        if self.formulation == "condensed":
            Pd, F2 = condensed_qp(self.Phi, self.Gamma, theta, self.horizon)
            return Pd[self.P_rows, self.P_cols], Pd, F2
        Q, R, P = theta.symmetrized()
        H = sp.block_diag([Q] * self.horizon + [P] + [R] * self.horizon).toarray()
        return 2.0 * H[self.P_rows, self.P_cols], None, None
