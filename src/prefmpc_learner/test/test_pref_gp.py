"""Tests of prefmpc_learner.peers.pref_gp (Laplace pairwise GP, EUBO) on hand-checkable cases."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import norm, spearmanr

from prefmpc_learner.peers import pref_gp


def _gram(X, lengthscale, outputscale):
    return np.asarray(pref_gp.kernel(jnp.asarray(X), jnp.asarray(X), lengthscale, outputscale))


def _direct_newton(K, pairs, y, iterations=60):
    """The MAP by Newton's method on f with K^-1 formed explicitly (the textbook form), and
    the Laplace evidence L - f'K^-1 f / 2 - log det(I + K W) / 2."""
    m, n = len(pairs), K.shape[0]
    D = np.zeros((m, n))
    D[np.arange(m), pairs[:, 0]] = 1 / np.sqrt(2)
    D[np.arange(m), pairs[:, 1]] = -1 / np.sqrt(2)
    Kinv = np.linalg.inv(K)
    f = np.zeros(n)
    for _ in range(iterations):
        z = D @ f
        rp, rn = norm.pdf(z) / norm.cdf(z), norm.pdf(z) / norm.cdf(-z)
        g = y * rp - (1 - y) * rn
        lam = y * rp * (z + rp) + (1 - y) * rn * (rn - z)
        W = D.T @ np.diag(lam) @ D
        f = f - np.linalg.solve(Kinv + W, Kinv @ f - D.T @ g)
    z = D @ f
    loglik = np.sum(y * norm.logcdf(z) + (1 - y) * norm.logcdf(-z))
    evidence = loglik - 0.5 * f @ Kinv @ f - 0.5 * np.linalg.slogdet(np.eye(n) + K @ W)[1]
    return f, evidence, Kinv, W


def test_two_points_one_comparison_solves_the_scalar_equation():
    """With K = s [[1, c], [c, 1]] and x0 preferred to x1, the MAP is f = (a, -a) where
    z = sqrt(2) a solves z = s (1 - c) r(z), r = phi / Phi (stationarity K^-1 f = D' g)."""
    X = np.array([[0.0], [0.7]])
    lengthscale, outputscale = 0.5, 2.0
    c = np.exp(-0.5 * 0.7**2 / lengthscale**2)
    z = brentq(
        lambda z: z - outputscale * (1 - c) * norm.pdf(z) / norm.cdf(z), 0.0, 10.0, xtol=1e-14
    )
    gp = pref_gp.fit(X, np.array([[0, 1]]), np.array([1.0]), (lengthscale,), (outputscale,))
    f = np.asarray(gp.f)[:2]
    np.testing.assert_allclose(f, [z / np.sqrt(2), -z / np.sqrt(2)], atol=1e-12)
    assert float(gp.loglik) == pytest.approx(norm.logcdf(z), abs=1e-9)  # JAX's log Phi


def test_map_evidence_and_posterior_equal_a_direct_newton_solve():
    rng = np.random.default_rng(0)
    X = rng.random((7, 2))
    pairs = np.array([[0, 1], [2, 3], [1, 4], [5, 6], [0, 6], [3, 2], [4, 5], [1, 0]])
    y = np.array([1, 0, 1, 1, 0.5, 1, 0, 1.0])  # with a tie and a contradiction
    lengthscale, outputscale = 0.5, 2.0
    gp = pref_gp.fit(X, pairs, y, (lengthscale,), (outputscale,))
    K = _gram(X, lengthscale, outputscale)
    f, evidence, Kinv, W = _direct_newton(K, pairs, y)
    np.testing.assert_allclose(np.asarray(gp.f)[:7], f, atol=1e-10)
    assert float(gp.log_evidence) == pytest.approx(evidence, abs=1e-10)
    assert int(gp.iterations) < pref_gp.NEWTON_ITERATIONS  # converged, not stopped
    Xc = rng.random((5, 2))
    mean, cov = pref_gp.posterior(gp, jnp.asarray(Xc))
    Kc = np.asarray(pref_gp.kernel(jnp.asarray(Xc), jnp.asarray(X), lengthscale, outputscale))
    A = Kc @ Kinv  # Laplace: mean K_c K^-1 f, cov K_cc - A K A' + A (K^-1 + W)^-1 A'
    expected = _gram(Xc, lengthscale, outputscale) - A @ K @ A.T + A @ np.linalg.inv(Kinv + W) @ A.T
    np.testing.assert_allclose(np.asarray(mean), Kc @ Kinv @ f, atol=1e-10)
    np.testing.assert_allclose(np.asarray(cov), expected, atol=1e-10)


def test_a_1d_latent_function_is_recovered_from_comparisons():
    """60 noise-free comparisons of random pairs of 30 points of u(x) = sin(2 pi x) on [0, 1]:
    the posterior mean ranks a grid as u does and peaks at u's maximiser x = 1/4."""
    rng = np.random.default_rng(1)
    X = rng.random((30, 1))
    pairs = np.array([rng.choice(30, 2, replace=False) for _ in range(60)])
    u = np.sin(2 * np.pi * X[:, 0])
    y = (u[pairs[:, 0]] > u[pairs[:, 1]]).astype(float)
    gp = pref_gp.fit(X, pairs, y)
    grid = np.linspace(0.0, 1.0, 101)[:, None]
    mean, cov = pref_gp.posterior(gp, jnp.asarray(grid))
    mean = np.asarray(mean)
    assert spearmanr(mean, np.sin(2 * np.pi * grid[:, 0])).statistic > 0.95
    assert abs(grid[np.argmax(mean), 0] - 0.25) <= 0.05
    assert np.all(np.diag(np.asarray(cov)) > -1e-12)
    assert float(gp.log_evidence) < 0.0


def test_the_grid_keeps_the_scales_of_largest_evidence():
    rng = np.random.default_rng(2)
    X = rng.random((12, 3))
    pairs = np.array([rng.choice(12, 2, replace=False) for _ in range(15)])
    y = (X[pairs[:, 0], 0] > X[pairs[:, 1], 0]).astype(float)
    best = pref_gp.fit(X, pairs, y)
    for ls in pref_gp.LENGTHSCALES:
        for os_ in pref_gp.OUTPUTSCALES:
            one = pref_gp.fit(X, pairs, y, (ls * np.sqrt(3),), (os_,))
            assert float(one.log_evidence) <= float(best.log_evidence) + 1e-12


def test_eubo_is_the_expected_maximum_of_the_pair():
    mean = jnp.array([0.3, -0.2, 0.1])
    L = np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [-0.3, 0.2, 0.5]])
    cov = jnp.asarray(L @ L.T)
    value = np.asarray(pref_gp.eubo(mean, cov))
    draws = np.random.default_rng(3).multivariate_normal(np.asarray(mean), np.asarray(cov), 400_000)
    for i in range(3):
        for j in range(3):
            mc = np.maximum(draws[:, i], draws[:, j]).mean()
            assert value[i, j] == pytest.approx(mc, abs=5e-3)
    np.testing.assert_allclose(np.diag(value), np.asarray(mean), atol=1e-6)  # max(f, f) = f


def test_eubo_pair_picks_the_best_valid_pair_of_the_candidates():
    rng = np.random.default_rng(4)
    X = rng.random((8, 2))
    pairs = np.array([[0, 1], [2, 3], [4, 5], [6, 7], [1, 2]])
    gp = pref_gp.fit(X, pairs, np.array([1.0, 0.0, 1.0, 1.0, 0.0]))
    candidates = rng.random((20, 2))
    i, j = pref_gp.eubo_pair(gp, candidates)
    value = np.asarray(pref_gp.eubo(*pref_gp.posterior(gp, jnp.asarray(candidates))))
    upper = np.triu(np.ones((20, 20), dtype=bool), k=1)
    assert i < j < 20
    assert value[i, j] == pytest.approx(value[upper].max(), abs=1e-12)
