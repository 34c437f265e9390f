"""The ceiling of a taste: CMA-ES finds a known optimum on a small case, deterministically."""

from __future__ import annotations

import numpy as np
import pytest

from prefmpc_learner.experiment.ceiling import ceiling, mean_score, theta_of
from prefmpc_learner.labellers.options import Units
from prefmpc_learner.labellers.quadratic import QuadraticCost
from prefmpc_plant.model import LinearPlant

Q_TASTE, R_TASTE = 1.0, 10.0


def scalar_plant() -> LinearPlant:
    """x+ = 1.2 x + u (unstable), |u| <= 100 (never active here), |x0| <= 1."""
    return LinearPlant(
        A=[[1.2]],
        B=[[1.0]],
        C=[[1.0]],
        Ts=1.0,
        u_min=[-100.0],
        u_max=[100.0],
        x_min=[-np.inf],
        x_max=[np.inf],
        x0_min=[-1.0],
        x0_max=[1.0],
    )


PLANT = scalar_plant()
TRAIN = np.linspace(-1.0, 1.0, 5)[:, None]


def taste() -> QuadraticCost:
    """J = sum x_t^2 + 10 sum (u_t / 100)^2 on the scaled variables (s_x = 1, s_u = 100)."""
    return QuadraticCost(np.eye(1) * Q_TASTE, np.eye(1) * R_TASTE, Units.of(PLANT))


def test_the_ceiling_of_a_quadratic_taste_is_the_mpc_with_the_tastes_own_weights():
    """With the input box inactive the MPC with a DARE terminal is the LQR of (Q, R), and over a
    long run the LQR of the taste's own weights (in plant units: Q 1, R 10 / 100^2) is the best
    linear law for the taste: only the ratio R / Q matters."""
    found = ceiling(taste(), PLANT, TRAIN, budget=120, seed=0, horizon=10, n_steps=60)
    log_ratio = found.params[1] - found.params[0]
    assert log_ratio == pytest.approx(np.log10(R_TASTE / 100.0**2), abs=0.05)
    optimum = theta_of(np.array([0.0, np.log10(R_TASTE / 100.0**2)]), PLANT)
    best = mean_score(taste(), PLANT, optimum, TRAIN, 10, 60)
    assert best <= found.train_score <= best * (1.0 + 1e-6)
    assert found.evaluations == 120
    np.testing.assert_array_equal(found.best_so_far(), np.minimum.accumulate(found.history))


def test_the_search_is_deterministic_under_its_seed():
    a = ceiling(taste(), PLANT, TRAIN, budget=30, seed=4, horizon=10, n_steps=20)
    b = ceiling(taste(), PLANT, TRAIN, budget=30, seed=4, horizon=10, n_steps=20, population=6)
    c = ceiling(taste(), PLANT, TRAIN, budget=30, seed=4, horizon=10, n_steps=20, population=6)
    d = ceiling(taste(), PLANT, TRAIN, budget=30, seed=5, horizon=10, n_steps=20, population=6)
    np.testing.assert_array_equal(b.history, c.history)
    assert not np.array_equal(c.history, d.history)
    assert a.history.size == b.history.size == 30
    # nothing global is drawn or seeded by the search (what cma does with its defaults)
    np.random.seed(0)  # noqa: NPY002
    before = np.random.random()  # noqa: NPY002
    np.random.seed(0)  # noqa: NPY002
    ceiling(taste(), PLANT, TRAIN, budget=12, seed=4, horizon=10, n_steps=20)
    assert np.random.random() == before  # noqa: NPY002


def test_per_output_weights_make_q_from_c_and_a_floor():
    theta = theta_of(np.array([2.0, 0.0]), PLANT, "per_output")
    assert theta.Q[0, 0] == pytest.approx(100.0 * (1.0 + 1e-3))
    with pytest.raises(ValueError, match="parameterization must be one of"):
        theta_of(np.zeros(2), PLANT, "full")
