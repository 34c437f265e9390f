"""Gaussian process on pairwise comparisons (Chu & Ghahramani 2005) with the Laplace
approximation, and the EUBO acquisition (Lin et al. 2022), in JAX.

A latent utility f ~ GP(0, k) with the squared-exponential kernel k(x, x') = s exp(-|x - x'|^2 /
(2 l^2)); a comparison of points a and b with label y in [0, 1] (1: a preferred, 0.5: a tie)
has the probit likelihood y log Phi(z) + (1 - y) log Phi(-z), z = (f_a - f_b) / sqrt(2) (unit
noise, as in BoTorch's PairwiseGP). The negative log posterior is strictly convex in f, so the
MAP is unique; it is found by Newton's method in the parametrization f = K alpha, written in the
space of the m comparisons: with D the scaled difference operator (z = D f), Lambda the
likelihood's curvature in z and S = Lambda^(1/2), W = D' Lambda D and

    (K^-1 + W)^-1 = K - K D' S B^-1 S D K,    B = I_m + S D K D' S  (symmetric positive definite),

so no matrix is inverted but B (the pair-space analogue of Rasmussen & Williams' Algorithm 3.1).
The Laplace evidence is log q(D) = L(f) - alpha' f / 2 - log det(B) / 2; the kernel's length and
output scales are chosen by it over a grid (one vmapped, jitted call). Points and comparisons
are padded to power-of-two capacities (compiled once per shape); a padded comparison has mask 0.

EUBO(a, b) = E[max(f_a, f_b)] under the posterior, in closed form for a Gaussian pair:
mu_b + d Phi(d / s) + s phi(d / s), d = mu_a - mu_b, s^2 = Var(f_a - f_b).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import cho_solve, solve_triangular
from jax.scipy.stats import norm
from jax.typing import ArrayLike

from prefmpc_learner.fit import surrogate  # noqa: F401  (float64 and single-threaded XLA first)
from prefmpc_learner.fit.surrogate import capacity

__all__ = [
    "LENGTHSCALES",
    "OUTPUTSCALES",
    "PairwiseGP",
    "eubo",
    "eubo_pair",
    "fit",
    "kernel",
    "posterior",
]

NEWTON_ITERATIONS = 50
"""At most this many Newton steps for the MAP (probit MAPs take ~5-15)."""
STEP_TOL = 1e-10
"""Newton stops once a step moves alpha by less than this (norm)."""
STEPS = jnp.asarray(np.append(0.5 ** np.arange(12), 0.0))
"""Step sizes tried by the line search (0 keeps the iterate: the objective never increases)."""
LENGTHSCALES = (0.1, 0.2, 0.4, 0.8, 1.6)
"""Length scales tried, times sqrt(d), for points in the unit cube [0, 1]^d."""
OUTPUTSCALES = (0.25, 1.0, 4.0, 16.0)
"""Prior variances of f tried (the probit noise is 1)."""


Carry = tuple[jax.Array, jax.Array, jax.Array]
"""Newton's loop state: (iterations, alpha, norm of the last step)."""


class PairwiseGP(NamedTuple):
    """The Laplace posterior of one fit (arrays padded to the capacities).

    ``f`` the MAP at the points ``X``, ``alpha`` = K^-1 f, ``chol`` the Cholesky factor of B,
    ``s`` = sqrt(Lambda) per comparison, ``pairs`` the compared indices, ``loglik`` the
    log-likelihood at the MAP, ``log_evidence`` the Laplace evidence, ``step`` the norm of the
    last Newton step and ``iterations`` how many were made.
    """

    X: jax.Array
    pairs: jax.Array
    alpha: jax.Array
    f: jax.Array
    chol: jax.Array
    s: jax.Array
    lengthscale: jax.Array
    outputscale: jax.Array
    loglik: jax.Array
    log_evidence: jax.Array
    step: jax.Array
    iterations: jax.Array


def kernel(A: jax.Array, B: jax.Array, lengthscale: ArrayLike, outputscale: ArrayLike) -> jax.Array:
    """Squared-exponential kernel matrix k(A_i, B_j)."""
    d2 = jnp.sum((A[:, None, :] - B[None, :, :]) ** 2, axis=-1)
    return jnp.asarray(outputscale) * jnp.exp(-0.5 * d2 / jnp.asarray(lengthscale) ** 2)


def _loglik(z: jax.Array, y: jax.Array, mask: jax.Array) -> jax.Array:
    return jnp.sum(mask * (y * norm.logcdf(z) + (1.0 - y) * norm.logcdf(-z)))


def _derivatives(z: jax.Array, y: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """dL/dz and Lambda = -d^2 L/dz^2 per comparison (inverse Mills ratio r = phi / Phi)."""
    r_pos = jnp.exp(norm.logpdf(z) - norm.logcdf(z))
    r_neg = jnp.exp(norm.logpdf(z) - norm.logcdf(-z))
    g = y * r_pos - (1.0 - y) * r_neg
    lam = y * r_pos * (z + r_pos) + (1.0 - y) * r_neg * (r_neg - z)
    return mask * g, mask * lam


def _diff(v: jax.Array, pairs: jax.Array) -> jax.Array:
    """D v: (v_a - v_b) / sqrt(2) per comparison (along the first axis)."""
    return (v[pairs[:, 0]] - v[pairs[:, 1]]) / math.sqrt(2.0)


def _diff_t(w: jax.Array, pairs: jax.Array, n: int) -> jax.Array:
    """D' w: the adjoint of `_diff`."""
    out = jnp.zeros((n, *w.shape[1:]), dtype=w.dtype)
    return out.at[pairs[:, 0]].add(w / math.sqrt(2.0)).at[pairs[:, 1]].add(-w / math.sqrt(2.0))


def _fit_one(
    X: jax.Array,
    pairs: jax.Array,
    y: jax.Array,
    mask: jax.Array,
    lengthscale: jax.Array,
    outputscale: jax.Array,
) -> PairwiseGP:
    n = X.shape[0]
    K = kernel(X, X, lengthscale, outputscale)
    DK = _diff(K, pairs)  # (m, n) = D K
    DKD = _diff(DK.T, pairs)  # (m, m) = D K D'
    eye = jnp.eye(pairs.shape[0])

    def psi(alpha: jax.Array) -> jax.Array:
        f = K @ alpha
        return -_loglik(_diff(f, pairs), y, mask) + 0.5 * alpha @ f

    def newton(alpha: jax.Array) -> jax.Array:
        z = DK @ alpha
        g, lam = _derivatives(z, y, mask)
        s = jnp.sqrt(lam)
        chol = jnp.linalg.cholesky(eye + s[:, None] * DKD * s[None, :])
        b = _diff_t(lam * z + g, pairs, n)  # W f + D' g
        return b - _diff_t(s * cho_solve((chol, True), s * (DK @ b)), pairs, n)

    def body(
        carry: tuple[jax.Array, jax.Array, jax.Array],
    ) -> tuple[jax.Array, jax.Array, jax.Array]:
        it, alpha, _ = carry
        direction = newton(alpha) - alpha
        values = jax.vmap(lambda t: psi(alpha + t * direction))(STEPS)
        t = STEPS[jnp.argmin(values)]
        return it + 1, alpha + t * direction, t * jnp.linalg.norm(direction)

    def unfinished(carry: Carry) -> jax.Array:
        it, _, step = carry
        return (it < NEWTON_ITERATIONS) & (step > STEP_TOL)

    iterations, alpha, step = jax.lax.while_loop(
        unfinished, body, (jnp.asarray(0), jnp.zeros(n), jnp.asarray(jnp.inf))
    )
    f = K @ alpha
    z = _diff(f, pairs)
    _, lam = _derivatives(z, y, mask)
    s = jnp.sqrt(lam)
    chol = jnp.linalg.cholesky(eye + s[:, None] * DKD * s[None, :])
    loglik = _loglik(z, y, mask)
    log_evidence = loglik - 0.5 * alpha @ f - jnp.sum(jnp.log(jnp.diag(chol)))
    scales = (lengthscale, outputscale)
    return PairwiseGP(X, pairs, alpha, f, chol, s, *scales, loglik, log_evidence, step, iterations)


_fit_grid = jax.jit(jax.vmap(_fit_one, in_axes=(None, None, None, None, 0, 0)))


def fit(
    X: np.ndarray,
    pairs: np.ndarray,
    y: np.ndarray,
    lengthscales: tuple[float, ...] | None = None,
    outputscales: tuple[float, ...] = OUTPUTSCALES,
) -> PairwiseGP:
    """The Laplace posterior of the comparisons ``pairs`` (m, 2) with labels ``y`` (m,) of the
    points ``X`` (n, d), with the (length, output) scales of largest evidence on the grid
    (default lengths `LENGTHSCALES` x sqrt(d); ties go to the first grid point)."""
    X = np.asarray(X, dtype=float)
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    n, d = X.shape
    m = pairs.shape[0]
    if lengthscales is None:
        lengthscales = tuple(v * math.sqrt(d) for v in LENGTHSCALES)
    n_cap, m_cap = capacity(n, 16), capacity(m, 16)
    Xp = np.zeros((n_cap, d))
    Xp[:n] = X
    pp = np.zeros((m_cap, 2), dtype=int)
    pp[:m] = pairs
    yp = np.zeros(m_cap)
    yp[:m] = y
    mask = np.zeros(m_cap)
    mask[:m] = 1.0
    ls, os_ = (np.array(v, dtype=float).ravel() for v in np.meshgrid(lengthscales, outputscales))
    grid = _fit_grid(jnp.asarray(Xp), jnp.asarray(pp), jnp.asarray(yp), jnp.asarray(mask),
                     jnp.asarray(ls), jnp.asarray(os_))  # fmt: skip
    best = int(np.argmax(np.asarray(grid.log_evidence)))
    return jax.tree_util.tree_map(lambda leaf: leaf[best], grid)


@jax.jit
def posterior(gp: PairwiseGP, Xc: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Posterior mean (c,) and covariance (c, c) of f at the points ``Xc`` (c, d)."""
    Kc = kernel(Xc, gp.X, gp.lengthscale, gp.outputscale)
    mean = Kc @ gp.alpha
    V = solve_triangular(gp.chol, gp.s[:, None] * _diff(Kc.T, gp.pairs), lower=True)
    return mean, kernel(Xc, Xc, gp.lengthscale, gp.outputscale) - V.T @ V


def eubo(mean: jax.Array, cov: jax.Array) -> jax.Array:
    """EUBO(i, j) = E[max(f_i, f_j)] for every pair of a Gaussian vector (c, c)."""
    var = jnp.diag(cov)
    s = jnp.sqrt(jnp.maximum(var[:, None] + var[None, :] - 2.0 * cov, 1e-18))
    d = mean[:, None] - mean[None, :]
    return mean[None, :] + d * norm.cdf(d / s) + s * norm.pdf(d / s)


@jax.jit
def _best_pair(gp: PairwiseGP, Xc: jax.Array, valid: jax.Array) -> jax.Array:
    value = eubo(*posterior(gp, Xc))
    c = Xc.shape[0]
    upper = jnp.triu(jnp.ones((c, c), dtype=bool), k=1) & valid[:, None] & valid[None, :]
    flat = jnp.argmax(jnp.where(upper, value, -jnp.inf))
    return jnp.stack([flat // c, flat % c])


def eubo_pair(gp: PairwiseGP, candidates: np.ndarray) -> tuple[int, int]:
    """The pair (i, j), i < j, of ``candidates`` (c, d) of largest EUBO (first on ties)."""
    candidates = np.asarray(candidates, dtype=float)
    c = candidates.shape[0]
    cap = capacity(c, 16)
    Xc = np.zeros((cap, candidates.shape[1]))
    Xc[:c] = candidates
    i, j = np.asarray(_best_pair(gp, jnp.asarray(Xc), jnp.arange(cap) < c))
    return int(i), int(j)
