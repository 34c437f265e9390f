"""Tests of prefmpc_learner.fit.recipes: prefmpc's fit does not depend on the units of x and u; the
bagged theta; expected error reduction against exact refits."""

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.fit import diagonal_fit
from prefmpc_learner.fit.diagonal_fit import diagonal_columns
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.prefmpc_fit import fit_prefmpc, scaled_rho
from prefmpc_learner.fit.surrogate import features
from prefmpc_learner.loop.acquisitions.eer import expected_pool_entropy
from prefmpc_learner.trajectory import Trajectory
from prefmpc_plant.model import oscillating_masses

LAYOUT = ProfileLayout(ALConfig().sizes.n_steps, 3, 2)


def _data(scale: float, n: int = 30):
    rng = np.random.default_rng(4)

    def trajs():
        x, u = rng.normal(size=(n, 31, 6)), rng.normal(size=(n, 30, 2))
        return features([Trajectory(x=scale * a, u=scale * b) for a, b in zip(x, u, strict=True)])

    fT, fS = trajs(), trajs()
    y = (rng.random(n) < 0.5).astype(float)
    return fT, fS, y


@pytest.mark.parametrize("penalty", ["ridge", "trace"])
def test_scaled_rho_follows_the_units(penalty):
    config = ALConfig.flat(penalty=penalty, matrices="diagonal")
    fT, fS, _ = _data(1.0)
    power = 2 if penalty == "ridge" else 1
    assert scaled_rho(config.fit, 10 * fT, 10 * fS, nu=2) == pytest.approx(
        10**power * scaled_rho(config.fit, fT, fS, nu=2), rel=1e-12
    )


def test_prefmpc_theta_is_unit_free():
    """Features scaled by a^2 (x and u in other units) give the same MPC theta."""
    plant = oscillating_masses()
    config = ALConfig.flat(label_model="none")
    fT, fS, y = _data(1.0)
    a = fit_prefmpc(
        config.fit, fT, fS, y, plant.A, plant.B, layout=LAYOUT, rng=np.random.default_rng(0)
    )
    b = fit_prefmpc(
        config.fit,
        100 * fT,
        100 * fS,
        y,
        plant.A,
        plant.B,
        layout=LAYOUT,
        rng=np.random.default_rng(0),
    )
    assert b.fit["rho"] == pytest.approx(1e4 * a.fit["rho"], rel=1e-12)
    for M in ("Q", "R", "P"):
        np.testing.assert_allclose(getattr(b.theta, M), getattr(a.theta, M), atol=1e-7)


def test_bagged_theta_is_the_mean_of_the_normalized_bootstrap_fits():
    plant = oscillating_masses()
    config = ALConfig.flat(ensemble=4, label_model="none")
    fT, fS, y = _data(1.0)
    bagged = fit_prefmpc(
        config.fit, fT, fS, y, plant.A, plant.B, layout=LAYOUT, rng=np.random.default_rng(3)
    )
    counts = np.random.default_rng(3).multinomial(y.size, np.full(y.size, 1 / y.size), size=4)
    rho = scaled_rho(config.fit, fT, fS, nu=2)
    boot = diagonal_fit.fit_many(fT, fS, y, counts.astype(float), rho, nu=2)
    mean_Q = sum(b.Q / ((np.trace(b.Q) + np.trace(b.R)) / 8) for b in boot) / 4
    s = (np.trace(bagged.theta.Q) - 6 * bagged.fit["floor"]) / np.trace(mean_Q)
    np.testing.assert_allclose(bagged.theta.Q, s * mean_Q + bagged.fit["floor"] * np.eye(6),
                               atol=1e-9)  # fmt: skip
    assert bagged.fit["bagged"]
    assert bagged.ensemble is None
    single = fit_prefmpc(ALConfig.flat(bagging=False, label_model="none").fit, fT, fS, y, plant.A,
                         plant.B, layout=LAYOUT, rng=np.random.default_rng(3))  # fmt: skip
    # the acquisition's fit, to rounding (a batch of 5 fits is not a batch of 1 for BLAS)
    np.testing.assert_allclose(bagged.weights, single.weights, rtol=1e-13, atol=1e-15)


def _entropy(Z):
    return (np.logaddexp(0.0, Z) - Z / (1.0 + np.exp(-Z))).sum(axis=-1)


def test_expected_error_reduction_follows_the_exact_refits():
    """The one-Newton-step refit ranks candidates as the certified refits on n + 1 labels do."""
    rng = np.random.default_rng(7)
    nx, nu, n, nc = 6, 2, 120, 12
    truth = rng.uniform(0.2, 2.0, size=2 * nx + nu)
    fT, fS, _ = _data(1.0, n=n + nc)
    cols = diagonal_columns(nx, nu)
    z = (fS - fT)[:, cols] @ truth / 40.0
    y = (rng.random(n + nc) < 1.0 / (1.0 + np.exp(-z))).astype(float)
    (fT, cT), (fS, cS), y = np.split(fT, [n]), np.split(fS, [n]), y[:n]
    rho = scaled_rho(ALConfig().fit, fT, fS, nu)
    fit = diagonal_fit.fit_many(fT, fS, y, np.ones((1, n)), rho, nu=nu)[0]
    approx = expected_pool_entropy(fT, fS, cT, cS, fit.w, rho, nu)

    p = 1.0 / (1.0 + np.exp(-(cS - cT) @ fit.w))
    exact = np.zeros(nc)
    for label, weight in ((1.0, p), (0.0, 1.0 - p)):
        refits = [
            diagonal_fit.fit_many(np.vstack([fT, cT[c]]), np.vstack([fS, cS[c]]),
                                  np.append(y, label), np.ones((1, n + 1)), rho, nu=nu)[0]
            for c in range(nc)
        ]  # fmt: skip
        exact += weight * _entropy(np.stack([r.w for r in refits]) @ (cS - cT).T)
    np.testing.assert_allclose(approx, exact, rtol=2e-2)
    assert np.argmin(approx) == np.argmin(exact)


def test_the_label_model_recipe_distils_the_cost_from_the_model_on_every_pair():
    plant = oscillating_masses()
    config = ALConfig.flat(ensemble=4)
    fT, fS, y = _data(1.0, n=40)
    g = np.random.default_rng(5).normal(size=(40, 61))
    with pytest.raises(ValueError, match="profiles"):
        fit_prefmpc(
            config.fit, fT, fS, y, plant.A, plant.B, layout=LAYOUT, rng=np.random.default_rng(0)
        )
    labelled = slice(0, 25)
    rest = slice(25, 40)
    fit = fit_prefmpc(config.fit, fT[labelled], fS[labelled], y[labelled], plant.A, plant.B,
                      layout=LAYOUT, rng=np.random.default_rng(0), profiles=g[labelled],
                      unlabelled=(fT[rest], fS[rest], g[rest]))  # fmt: skip
    assert fit.fit["n_rows"] == 40
    assert fit.label_model is not None
    # the cost fit of every pair labelled with the model's probability (to rounding: the
    # probabilities here are computed apart)
    p = 1.0 / (1.0 + np.exp(-fit.label_model.logit(g)))
    plain = fit_prefmpc(ALConfig.flat(ensemble=4, label_model="none").fit, fT, fS, p, plant.A,
                        plant.B, layout=LAYOUT, rng=np.random.default_rng(0))  # fmt: skip
    np.testing.assert_allclose(fit.weights, plain.weights, rtol=1e-12, atol=1e-18)
    for M in ("Q", "R", "P"):
        np.testing.assert_allclose(getattr(fit.theta, M), getattr(plain.theta, M), rtol=1e-10)
