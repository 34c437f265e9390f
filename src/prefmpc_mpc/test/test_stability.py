"""Tests of prefmpc_mpc.stability: the DARE terminal cost, the stabilizing theta, the check."""

import numpy as np
import pytest

from prefmpc_mpc.mpc import MPC
from prefmpc_mpc.stability import (
    check_theta,
    dare_terminal,
    stabilizing_theta,
    unconstrained_gain,
)
from prefmpc_mpc.theta import Theta
from prefmpc_plant.model import oscillating_masses


@pytest.fixture(scope="module")
def plant():
    return oscillating_masses()


def test_dare_terminal_solves_the_riccati_equation(plant):
    A, B = plant.A, plant.B
    Q, R = np.diag([1.0, 2.0, 3.0, 0.1, 0.1, 0.1]), np.diag([0.5, 0.2])
    P = dare_terminal(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    np.testing.assert_allclose(A.T @ P @ A - A.T @ P @ B @ K + Q, P, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(P, P.T)


def test_the_stabilizing_theta_makes_the_mpc_the_lqr(plant):
    """With the DARE terminal cost the unconstrained MPC gain is the LQR gain, any horizon."""
    Q = np.diag([4.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # low rank: velocities unpenalized
    R = np.diag([1e-9, 0.3])  # R -> 0 in one input
    theta = stabilizing_theta(plant.A, plant.B, Q, R, np.zeros((6, 6)), floor=1e-3)
    assert np.trace(theta.Q) + np.trace(theta.R) == pytest.approx(8 * (1 + 1e-3))
    assert np.linalg.eigvalsh(theta.R).min() >= 1e-3 - 1e-15
    K_lqr = -np.linalg.solve(theta.R + plant.B.T @ theta.P @ plant.B, plant.B.T @ theta.P @ plant.A)
    for horizon in (1, 5, 30):
        np.testing.assert_allclose(
            unconstrained_gain(plant.A, plant.B, theta, horizon), K_lqr, rtol=1e-6, atol=1e-8
        )
    check = check_theta(plant, theta, 30)
    assert check.stable
    assert check.spectral_radius < 1.0
    # the gain is what the project's MPC applies near the origin (no active constraint)
    mpc = MPC(plant, theta, horizon=30)
    x = 1e-3 * np.arange(1.0, 7.0)
    np.testing.assert_allclose(mpc(x), K_lqr @ x, rtol=1e-6, atol=1e-10)


def test_a_theta_that_ignores_the_state_is_flagged(plant):
    """Q = P = 0: the MPC never acts, the undamped plant keeps oscillating (radius 1)."""
    theta = Theta(Q=np.zeros((6, 6)), R=np.eye(2), P=np.zeros((6, 6)))
    check = check_theta(plant, theta, 30)
    assert not check.stable
    assert check.spectral_radius == pytest.approx(1.0, abs=1e-9)
    assert "spectral radius" in check.reason
    assert check.as_dict()["stable"] is False


def test_nothing_learned_gives_identities(plant):
    zero6, zero2 = np.zeros((6, 6)), np.zeros((2, 2))
    theta = stabilizing_theta(plant.A, plant.B, zero6, zero2, zero6, floor=0.0)
    np.testing.assert_allclose(theta.Q, np.eye(6))
    np.testing.assert_allclose(theta.R, np.eye(2))
    assert check_theta(plant, theta, 30).stable
