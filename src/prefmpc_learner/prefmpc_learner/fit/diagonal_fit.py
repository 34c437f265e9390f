"""Certified fit of eq:learn:prob with diagonal Q, R, P and a ridge penalty (prefmpc's default).

With d = (diag Q, diag R, diag P) >= 0 the surrogate is sigma(T) = phi_d(T) . d (the diagonal
columns of `surrogate.features`) and the problem

    minimize_d  F(d) = (1/sum s) sum_l s_l (softplus(z_l) - y_l z_l) + rho ||d||^2,  d >= 0,
    z_l = g_l . d,  g_l = phi_d(S_l) - phi_d(T_l)

is strongly convex (modulus 2 rho): its minimiser is unique, so the fit is a function of the
labels alone. Why ridge and not the paper's trace penalty rho (tr Q + tr R + tr P): on a
diagonal that is an l1 norm, which zeroes entries; measured on this plant it zeroed every
position weight on some seeds, leaving an MPC that penalizes only velocities and never settles
(docs/results.md). Solved by projected Newton (Bertsekas 1982) in NumPy, vectorized over
problems that share the rows and differ in weights s and rho (cross-validation folds x rho grid,
the fit on every label together with its bootstrap ensemble); each step works on the problems
still running. Why NumPy and not JAX: with 7 unknowns and at most a few hundred rows, a jitted
vmapped loop spent its time in XLA's per-operation overhead and in compiling (or loading) one
program per row capacity; measured on the 384 fits of three experiment seeds, 15 ms a call in
JAX against 6 ms here (docs/benchmarks.md).

Certificate: strong convexity gives F(d') >= F(d) + g.(d' - d) + rho ||d' - d||^2 for every
feasible d', so F(d) - F* <= sum_i max over t >= -d_i of -(g_i t + rho t^2), which is
g_i^2 / (4 rho) where the unconstrained step stays feasible and g_i d_i - rho d_i^2 otherwise:
a rigorous bound from the gradient alone.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.special import expit

__all__ = [
    "DiagonalFit",
    "diagonal_columns",
    "diagonal_columns_of_width",
    "fit_many",
    "solve_nonnegative",
]

ITERATIONS = 100
"""Most projected Newton steps per problem: ~10-20 typically, up to ~60 for separable labels at
rho = 1e-5 (the optimum is far from the start)."""
STOP_DISTANCE = 1e-9
"""A problem stops once its certified distance to the minimiser, sqrt(gap / rho) by strong
convexity, is below this relative to max(1, max d): the same labels then give the same theta to
1e-8 whatever the number of steps, while staying above the rounding floor of the gradient
(measured: ~1e-10 for rho = 10 on 300 labels). At small rho the floor can be higher: on 105 of
the 3,264 fits of three experiment seeds F stopped resolving a Newton step (gradient ~1e-9)
before the bound, which divides by the smallest curvature 2 rho, reached 1e-9 (worst 2e-6);
the step there was ~1e-8, and the relative gap ~1e-14."""
STEPS = 0.5 ** np.arange(30)
"""Step sizes tried by the line search, largest first."""
CERTIFIED_REL_GAP = 1e-6


class DiagonalFit(NamedTuple):
    """One certified fit: the matrices, the full-width weights w = (vec Q, vec R, vec P), the
    objective, the certified bound ``gap`` on F - F*, ``rel_gap`` = gap / max(1, |F|), and the
    projected Newton ``steps`` taken."""

    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    w: np.ndarray
    loss: float
    gap: float
    rel_gap: float
    converged: bool
    rho: float
    steps: int


def diagonal_columns(nx: int, nu: int) -> np.ndarray:
    """Columns of `surrogate.features` that hold the diagonals of Q, R and P (in that order)."""
    q = [i * nx + i for i in range(nx)]
    r = [nx * nx + i * nu + i for i in range(nu)]
    p = [nx * nx + nu * nu + i * nx + i for i in range(nx)]
    return np.array(q + r + p)


def diagonal_columns_of_width(n_features: int, nu: int) -> np.ndarray:
    """`diagonal_columns` of features of width n_features = 2 nx^2 + nu^2."""
    return diagonal_columns(round(np.sqrt((n_features - nu * nu) / 2)), nu)


def _objective(
    z: np.ndarray, d: np.ndarray, y: np.ndarray, s: np.ndarray, rho: np.ndarray
) -> np.ndarray:
    """F at points d (..., m) with margins z = G d (..., n), normalized weights s and rho (...)."""
    return np.sum(s * (np.logaddexp(z, 0.0) - y * z), axis=-1) + rho * np.sum(d * d, axis=-1)


def _gap(d: np.ndarray, g: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """The strong-convexity bound on F(d) - F* of each row (see the module docstring)."""
    r = rho[:, None]
    inside = -g / (2.0 * r) >= -d
    return np.sum(np.where(inside, g * g / (4.0 * r), g * d - r * d * d), axis=-1)


def _newton_dense(
    G: np.ndarray, curv: np.ndarray, r: np.ndarray, free: np.ndarray, g: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The projected Newton direction on the free coordinates, and the Hessians (K, m, m)."""
    m = G.shape[1]
    eye = np.eye(m)
    H = (G.T[None] * curv[:, None, :]) @ G + 2.0 * r[:, None, None] * eye
    Hf = np.where(free[:, :, None] & free[:, None, :], H, eye)
    return -np.linalg.solve(Hf, np.where(free, g, 0.0)[:, :, None])[:, :, 0], H


def _newton_low_rank(
    G: np.ndarray, curv: np.ndarray, r: np.ndarray, free: np.ndarray, g: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`_newton_dense` with fewer rows n than unknowns m: the free block of G' C G + 2 r I
    inverted by the Woodbury identity in the n-dimensional row space (A = C^1/2 G_free,
    (A'A + 2r I)^-1 v = (v - A'(A A' + 2r I)^-1 A v) / 2r), and, instead of the Hessians,
    the row-space matrices (K, n, n) whose largest eigenvalue (plus 2r) is the Hessian's."""
    A = np.sqrt(curv)[:, :, None] * G[None] * free[:, None, :]  # (K, n, m)
    v = np.where(free, g, 0.0)
    two_r = 2.0 * r[:, None, None]
    M = A @ np.swapaxes(A, 1, 2) + two_r * np.eye(G.shape[0])
    Av = np.einsum("knm,km->kn", A, v)
    direction = v - np.einsum("knm,kn->km", A, np.linalg.solve(M, Av[:, :, None])[:, :, 0])
    full = np.sqrt(curv)[:, :, None] * G[None]
    return -direction / two_r[:, :, 0], full @ np.swapaxes(full, 1, 2)


def solve_nonnegative(
    G: np.ndarray, y: np.ndarray, S: np.ndarray, rho: np.ndarray, iterations: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Projected Newton for every (weights, rho) row; returns d, F, gap, steps per problem.

    A problem stops once its certified distance to the minimiser is below `STOP_DISTANCE` or a
    step changes nothing; each step works on the problems still running only. With fewer rows
    than unknowns (a model of a few answers on many features) the Newton step is solved in the
    row space (`_newton_low_rank`), the same step to rounding at a fraction of the cost. A
    row's result can differ in its last bits with the rows beside it (BLAS takes other kernels
    for other batch sizes), never by more than rounding.
    """
    K, m = S.shape[0], G.shape[1]
    low_rank = G.shape[0] < m
    s = S / S.sum(axis=1, keepdims=True)
    D = np.ones((K, m))
    steps = np.zeros(K, dtype=int)
    running = np.ones(K, dtype=bool)
    for _ in range(iterations):
        idx = np.flatnonzero(running)
        if idx.size == 0:
            break
        d, sk, r = D[idx], s[idx], rho[idx]
        z = d @ G.T
        p = expit(z)
        g = (sk * (p - y)) @ G + 2.0 * r[:, None] * d
        f0 = _objective(z, d, y, sk, r)
        scale = STOP_DISTANCE * np.maximum(1.0, d.max(axis=1))
        converged = _gap(d, g, r) <= r * scale * scale
        free = ~((d <= 1e-14) & (g > 0.0))
        step = _newton_low_rank if low_rank else _newton_dense
        newton, H = step(G, sk * p * (1.0 - p), r, free, g)
        # active coordinates go to their bound exactly (a leftover 1e-14 would keep the
        # certificate's g_i d_i term, and the stop, from reaching rounding level)
        dx = np.where(free, newton, -d)
        # Armijo backtracking on the projection arc. The full Newton step first: where it
        # passes it is the pick. Elsewhere every step size at once, of the Newton direction
        # and (where its reduced Hessian misleads near a bound) of the gradient direction
        # scaled by the Hessian's norm; the first that passes, else the lowest.
        new = np.maximum(d + dx, 0.0)
        f1 = _objective(new @ G.T, new, y, sk, r)
        ok = f1 <= f0 + 1e-4 * np.sum((new - d) * g, axis=1)
        rest = np.flatnonzero(~ok)
        if rest.size:
            top = np.linalg.eigvalsh(H[rest])[:, -1:] + (2.0 * r[rest, None] if low_rank else 0.0)
            dirs = np.stack([dx[rest], -g[rest] / top], axis=1)
            trials = d[rest, None, None, :] + STEPS[None, None, :, None] * dirs[:, :, None, :]
            trials = np.maximum(trials, 0.0).reshape(rest.size, -1, m)
            ft = _objective(trials @ G.T, trials, y, sk[rest, None, :], r[rest, None])
            passes = ft <= f0[rest, None] + 1e-4 * np.einsum(
                "ktm,km->kt", trials - d[rest, None, :], g[rest]
            )
            pick = np.where(passes.any(axis=1), passes.argmax(axis=1), ft.argmin(axis=1))
            new[rest] = trials[np.arange(rest.size), pick]
            f1[rest] = ft[np.arange(rest.size), pick]
        new = np.where(((f1 <= f0) & ~converged)[:, None], new, d)
        D[idx] = new
        steps[idx] += 1
        running[idx] = ~(converged | np.all(new == d, axis=1))
    z = D @ G.T
    g = (s * (expit(z) - y)) @ G + 2.0 * rho[:, None] * D
    return D, _objective(z, D, y, s, rho), _gap(D, g, rho), steps


def fit_many(
    features_T: npt.ArrayLike,
    features_S: npt.ArrayLike,
    labels: npt.ArrayLike,
    weights: npt.ArrayLike,
    rho: npt.ArrayLike,
    *,
    nu: int,
    iterations: int = ITERATIONS,
) -> list[DiagonalFit]:
    """Solve K instances (rows of ``weights``, entries of ``rho``) on the same labelled pairs.

    Args:
        features_T, features_S: (n, F) `surrogate.features` of the first / second trajectories.
        labels: (n,) y in [0, 1] (1: T preferred; 0.5: a tie, a soft label).
        weights: (K, n) sample weights >= 0 (0 leaves a row out; counts = a bootstrap).
        rho: scalar or (K,) ridge weights > 0.
        nu: number of inputs (F = 2 nx^2 + nu^2).
    """
    fT = np.asarray(features_T, dtype=float)
    G_full = np.asarray(features_S, dtype=float) - fT
    n, F = G_full.shape
    nx = round(np.sqrt((F - nu * nu) / 2))
    cols = diagonal_columns(nx, nu)
    S = np.atleast_2d(np.asarray(weights, dtype=float))
    K = S.shape[0]
    rhos = np.broadcast_to(np.asarray(rho, dtype=float), (K,)).copy()
    if not np.all(rhos > 0.0) or S.shape[1] != n or np.any(S < 0.0):
        raise ValueError("need rho > 0 and (K, n) non-negative weights")
    G = np.ascontiguousarray(G_full[:, cols])
    d, loss, gap, steps = solve_nonnegative(
        G, np.asarray(labels, dtype=float), S, rhos, int(iterations)
    )
    out = []
    for k in range(K):
        dq, dr, dp = np.split(d[k], [nx, nx + nu])
        Q, R, P = np.diag(dq), np.diag(dr), np.diag(dp)
        w = np.concatenate([Q.ravel(), R.ravel(), P.ravel()])
        rel = float(gap[k]) / max(1.0, abs(float(loss[k])))
        certified = rel <= CERTIFIED_REL_GAP
        out.append(DiagonalFit(Q, R, P, w, float(loss[k]), float(gap[k]), rel, certified,
                               float(rhos[k]), int(steps[k])))  # fmt: skip
    return out
