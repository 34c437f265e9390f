"""Tests of prefmpc_learner.recipes: prefmpc's fit does not depend on the units of x and u."""

import numpy as np
import pytest

from prefmpc_learner.problem import ALConfig
from prefmpc_learner.recipes import fit_prefmpc, scaled_rho
from prefmpc_learner.surrogate import features
from prefmpc_learner.trajectory import Trajectory
from prefmpc_plant.model import oscillating_masses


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
    config = ALConfig(penalty=penalty, matrices="diagonal")
    fT, fS, _ = _data(1.0)
    power = 2 if penalty == "ridge" else 1
    assert scaled_rho(config, 10 * fT, 10 * fS, nu=2) == pytest.approx(
        10**power * scaled_rho(config, fT, fS, nu=2), rel=1e-12
    )


def test_prefmpc_theta_is_unit_free():
    """Features scaled by a^2 (x and u in other units) give the same MPC theta."""
    plant = oscillating_masses()
    config = ALConfig()
    rng = np.random.default_rng(0)
    fT, fS, y = _data(1.0)
    a = fit_prefmpc(config, fT, fS, y, plant.A, plant.B, rng=rng)
    b = fit_prefmpc(config, 100 * fT, 100 * fS, y, plant.A, plant.B, rng=rng)
    assert b.fit["rho"] == pytest.approx(1e4 * a.fit["rho"], rel=1e-12)
    for M in ("Q", "R", "P"):
        np.testing.assert_allclose(getattr(b.theta, M), getattr(a.theta, M), atol=1e-7)
