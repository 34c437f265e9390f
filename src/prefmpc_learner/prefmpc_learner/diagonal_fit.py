"""Certified fit of eq:learn:prob with diagonal Q, R, P and a ridge penalty (prefmpc's default).

With d = (diag Q, diag R, diag P) >= 0 the surrogate is sigma(T) = phi_d(T) . d (the diagonal
columns of `surrogate.features`) and the problem

    minimize_d  F(d) = (1/sum s) sum_l s_l (softplus(z_l) - y_l z_l) + rho ||d||^2,  d >= 0,
    z_l = g_l . d,  g_l = phi_d(S_l) - phi_d(T_l)

is strongly convex (modulus 2 rho): its minimiser is unique, so the fit is a function of the
labels alone. Why ridge and not the paper's trace penalty rho (tr Q + tr R + tr P): on a
diagonal that is an l1 norm, which zeroes entries; measured on this plant it zeroed every
position weight on some seeds, leaving an MPC that penalizes only velocities and never settles
(see the README). Solved by projected Newton (Bertsekas 1982) in JAX, vmapped over problems
that share the rows and differ in weights s and rho (cross-validation folds x rho grid,
bootstrap ensembles), with a fixed number of iterations and rows padded to power-of-two
capacities (compiled once per shape).

Certificate: strong convexity gives F(d') >= F(d) + g.(d' - d) + rho ||d' - d||^2 for every
feasible d', so F(d) - F* <= sum_i max over t >= -d_i of -(g_i t + rho t^2), which is
g_i^2 / (4 rho) where the unconstrained step stays feasible and g_i d_i - rho d_i^2 otherwise:
a rigorous bound from the gradient alone.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

from prefmpc_learner import surrogate  # noqa: F401  (float64 and single-threaded XLA first)
from prefmpc_learner.surrogate import capacity

__all__ = ["DiagonalFit", "diagonal_columns", "diagonal_columns_of_width", "fit_many"]

ITERATIONS = 100
"""Most projected Newton steps per problem: ~10-20 typically, up to ~60 for separable labels at
rho = 1e-5 (the optimum is far from the start)."""
STOP_DISTANCE = 1e-9
"""A problem stops once its certified distance to the minimiser, sqrt(gap / rho) by strong
convexity, is below this relative to max(1, max d): the same labels then give the same theta to
1e-8 whatever the number of steps, while staying above the rounding floor of the gradient
(measured: ~1e-10 for rho = 10 on 300 labels)."""
STEPS = jnp.asarray(0.5 ** np.arange(30))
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


def _objective(d, G, y, s, rho):
    z = G @ d
    return jnp.sum(s * (jax.nn.softplus(z) - y * z)) + rho * (d @ d)


def _gap(d, g, rho):
    """The strong-convexity bound on F(d) - F* (see the module docstring)."""
    t = -g / (2.0 * rho)
    inside = t >= -d
    return jnp.sum(jnp.where(inside, g * g / (4.0 * rho), g * d - rho * d * d))


@partial(jax.jit, static_argnames=("iterations",))
def _fit_batch(
    G: jax.Array, y: jax.Array, S: jax.Array, rho: jax.Array, *, iterations: int
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Projected Newton for every (weights, rho) row; returns d, F, gap, steps per problem.

    A problem stops once its certified distance to the minimiser is below `STOP_DISTANCE` or a
    step changes nothing; under vmap the batch runs until its slowest member stops, and a stopped
    member's iterate stays as it is.
    """

    def one(s, r):
        s = s / jnp.sum(s)
        m = G.shape[1]

        def gradient(d):
            return G.T @ (s * (jax.nn.sigmoid(G @ d) - y)) + 2.0 * r * d

        def step(carry):
            d, i, _ = carry
            p = jax.nn.sigmoid(G @ d)
            g = G.T @ (s * (p - y)) + 2.0 * r * d
            f0 = _objective(d, G, y, s, r)
            scale = STOP_DISTANCE * jnp.maximum(1.0, jnp.max(d))
            converged = _gap(d, g, r) <= r * scale * scale
            active = (d <= 1e-14) & (g > 0.0)
            H = (G.T * (s * p * (1.0 - p))) @ G + 2.0 * r * jnp.eye(m)
            free = ~active
            Hf = jnp.where(free[:, None] & free[None, :], H, jnp.eye(m))
            # active coordinates go to their bound exactly (a leftover 1e-14 would keep the
            # certificate's g_i d_i term, and the stop, from reaching rounding level)
            dx = jnp.where(free, -jnp.linalg.solve(Hf, jnp.where(free, g, 0.0)), -d)
            # Armijo backtracking on the projection arc, every step size at once; candidates:
            # the Newton direction and (where its reduced Hessian misleads near a bound) the
            # gradient direction scaled by the Hessian's norm
            lipschitz = jnp.linalg.norm(H, ord=2)
            dirs = jnp.stack([dx, -g / lipschitz])
            trials = jnp.maximum(
                d[None, None, :] + STEPS[None, :, None] * dirs[:, None, :], 0.0
            ).reshape(-1, m)
            f1 = jax.vmap(lambda t: _objective(t, G, y, s, r))(trials)
            ok = f1 <= f0 + 1e-4 * ((trials - d[None, :]) @ g)
            pick = jnp.where(ok.any(), jnp.argmax(ok), jnp.argmin(f1))
            new = jnp.where((f1[pick] <= f0) & ~converged, trials[pick], d)
            return new, i + 1, converged | jnp.all(new == d)

        d, steps, _ = jax.lax.while_loop(
            lambda c: (c[1] < iterations) & ~c[2], step, (jnp.ones(m), 0, False)
        )
        return d, _objective(d, G, y, s, r), _gap(d, gradient(d), r), steps

    return jax.vmap(one)(S, rho)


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
    cap = capacity(n)
    G = np.zeros((cap, cols.size))
    G[:n] = G_full[:, cols]
    yp = np.zeros(cap)
    yp[:n] = np.asarray(labels, dtype=float)
    Sp = np.zeros((K, cap))
    Sp[:, :n] = S
    arrays = (jnp.asarray(a) for a in (G, yp, Sp, rhos))
    d, loss, gap, steps = (np.asarray(a) for a in _fit_batch(*arrays, iterations=int(iterations)))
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
