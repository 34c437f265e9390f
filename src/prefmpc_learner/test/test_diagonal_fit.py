"""Tests of prefmpc_learner.fit.diagonal_fit: certified, unique, equal to an independent solver."""

import cvxpy as cp
import numpy as np
import pytest

from prefmpc_learner.fit.diagonal_fit import ITERATIONS, diagonal_columns, fit_many
from prefmpc_learner.fit.surrogate import features
from prefmpc_learner.trajectory import Trajectory


def _pairs(n: int, seed: int = 0):
    """n random trajectory pairs (outer-product statistics as real ones) and noisy labels of a
    ground-truth diagonal cost."""
    rng = np.random.default_rng(seed)

    def trajs():
        return [
            Trajectory(x=0.1 * rng.normal(size=(31, 6)), u=rng.normal(size=(30, 2)))
            for _ in range(n)
        ]

    fT, fS = features(trajs()), features(trajs())
    d_true = np.zeros(14)
    d_true[[0, 1, 2, 6]] = [5.0, 5.0, 5.0, 0.1]
    z = (fS - fT)[:, diagonal_columns(6, 2)] @ d_true
    y = (rng.random(n) < 1.0 / (1.0 + np.exp(-z))).astype(float)
    y[:3] = 0.5  # ties are soft labels
    return fT, fS, y


def _reference(fT, fS, y, s, rho):
    """The same problem through CVXPY and Clarabel (exponential cones)."""
    G = (fS - fT)[:, diagonal_columns(6, 2)]
    d = cp.Variable(14, nonneg=True)
    z = G @ d
    loss = cp.sum(cp.multiply(s, cp.logistic(z) - cp.multiply(y, z))) / s.sum()
    cp.Problem(cp.Minimize(loss + rho * cp.sum_squares(d))).solve(solver=cp.CLARABEL)
    return d.value


def _objective(fT, fS, y, d, rho):
    z = (fS - fT)[:, diagonal_columns(6, 2)] @ d
    return float(np.mean(np.logaddexp(0.0, z) - y * z) + rho * d @ d)


@pytest.mark.parametrize("n", [40, 300])
def test_certified_and_equal_to_clarabel(n):
    fT, fS, y = _pairs(n)
    rho = np.array([1e-3, 1e-1])
    fits = fit_many(fT, fS, y, np.ones((2, n)), rho, nu=2)
    for fit, r in zip(fits, rho, strict=True):
        assert fit.converged
        assert fit.rel_gap <= 1e-6
        d = np.concatenate([np.diag(fit.Q), np.diag(fit.R), np.diag(fit.P)])
        assert np.all(d >= 0.0)
        ref = _reference(fT, fS, y, np.ones(n), r)
        # Clarabel stops at its own tolerance: our objective is no worse, the points agree
        assert fit.loss <= _objective(fT, fS, y, ref, r) + 1e-10
        np.testing.assert_allclose(d, ref, atol=1e-3)
        assert fit.w.shape == (76,)
        assert np.count_nonzero(fit.w) <= 14


def test_unique_whatever_the_row_order_and_weights_drop_rows():
    fT, fS, y = _pairs(60, seed=1)
    perm = np.random.default_rng(3).permutation(60)
    a = fit_many(fT, fS, y, np.ones((1, 60)), 1e-2, nu=2)[0]
    b = fit_many(fT[perm], fS[perm], y[perm], np.ones((1, 60)), 1e-2, nu=2)[0]
    np.testing.assert_allclose(a.w, b.w, atol=1e-8)
    keep = np.arange(60) % 3 != 0
    c = fit_many(fT, fS, y, keep[None, :].astype(float), 1e-2, nu=2)[0]
    d = fit_many(fT[keep], fS[keep], y[keep], np.ones((1, keep.sum())), 1e-2, nu=2)[0]
    np.testing.assert_allclose(c.w, d.w, atol=1e-8)
    # one batched call equals the single fits
    both = fit_many(fT, fS, y, np.stack([np.ones(60), keep]), [1e-2, 1e-2], nu=2)
    np.testing.assert_allclose(both[0].w, a.w, atol=1e-12)
    np.testing.assert_allclose(both[1].w, c.w, atol=1e-12)


def test_bad_input_is_refused():
    fT, fS, y = _pairs(5)
    with pytest.raises(ValueError, match="rho"):
        fit_many(fT, fS, y, np.ones((1, 5)), 0.0, nu=2)
    with pytest.raises(ValueError, match="weights"):
        fit_many(fT, fS, y, -np.ones((1, 5)), 1.0, nu=2)


@pytest.mark.parametrize("rho", [1e-6, 1e-4])
def test_small_rho_stops_early_at_a_certified_point(rho):
    """The default rule's rho is small (separable labels drive d far from the start): the fit
    stops on its certificate well before the step budget, at the minimiser to 1e-8."""
    fT, fS, y = _pairs(40, seed=2)
    fit = fit_many(fT, fS, y, np.ones((1, 40)), rho, nu=2)[0]
    assert fit.converged
    assert fit.steps < ITERATIONS
    longer = fit_many(fT, fS, y, np.ones((1, 40)), rho, nu=2, iterations=4 * ITERATIONS)[0]
    scale = max(1.0, np.abs(longer.w).max())
    np.testing.assert_allclose(fit.w, longer.w, atol=1e-8 * scale)
    assert np.sqrt(fit.gap / rho) <= 1e-8 * scale  # the certified distance to the minimiser
