"""MuJoCo plants: the linearization (MuJoCo's derivatives composed over the period) against
finite differences of the real step, the batched rollout against the step, the recoverable
region, names and units, and the operating point."""

from __future__ import annotations

import numpy as np
import pytest

from prefmpc_plant.model import MODELS_DIR
from prefmpc_plant.mujoco_models import cartpole, planar_quadrotor
from prefmpc_plant.mujoco_plant import MujocoPlant
from prefmpc_plant.nonlinear import left_region

PLANTS = {"cartpole": cartpole, "planar_quadrotor": planar_quadrotor}


@pytest.fixture(scope="module", params=sorted(PLANTS))
def plant(request):
    return PLANTS[request.param]()


def jacobians(plant, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Centred finite differences of the plant's whole-period step at the origin."""
    nx, nu = plant.nx, plant.nu
    zx, zu = np.zeros(nx), np.zeros(nu)
    A = np.column_stack(
        [(plant.step(h * e, zu) - plant.step(-h * e, zu)) / (2 * h) for e in np.eye(nx)]
    )
    B = np.column_stack(
        [(plant.step(zx, h * e) - plant.step(zx, -h * e)) / (2 * h) for e in np.eye(nu)]
    )
    return A, B


def test_the_mpc_model_is_the_derivative_of_the_whole_period(plant):
    assert plant.substeps > 1  # the period is several MuJoCo timesteps: composed, not one
    A, B = jacobians(plant)
    np.testing.assert_allclose(plant.A, A, atol=1e-8)
    np.testing.assert_allclose(plant.B, B, atol=1e-8)
    one = MujocoPlant(plant.xml, substeps=1, outputs=plant.output_names, x0_max=plant.x0_max,
                      region_max=plant.region_max)  # fmt: skip
    assert np.abs(one.A - plant.A).max() > 1e-3  # one timestep's model is another model


@pytest.mark.parametrize("ts", [0.05, 0.075])
def test_another_period_is_linearized_over_its_own_substeps(ts):
    plant = cartpole().with_period(ts)
    assert (plant.Ts, plant.substeps) == (pytest.approx(ts), round(ts / 0.025))
    A, B = jacobians(plant)
    np.testing.assert_allclose(plant.A, A, atol=1e-8)
    np.testing.assert_allclose(plant.B, B, atol=1e-8)
    with pytest.raises(ValueError, match="not a whole number"):
        cartpole().with_period(0.06)


def test_the_batched_rollout_equals_the_step_bit_for_bit(plant):
    rng = np.random.default_rng(0)
    X = plant.sample_x0(rng, 64)
    U = rng.uniform(plant.u_min, plant.u_max, size=(64, plant.nu))
    one = np.stack([plant.step(x, u) for x, u in zip(X, U, strict=True)])
    np.testing.assert_array_equal(plant.step_batch(X, U), one)
    threaded = PLANTS[plant.name](threads=2)
    np.testing.assert_array_equal(threaded.step_batch(X, U), one)


def test_a_step_depends_on_its_state_and_input_alone(plant):
    rng = np.random.default_rng(1)
    x, u = plant.sample_x0(rng, 1)[0], plant.u_max * 0.3
    first = plant.step(x, u)
    plant.step(plant.x0_max, plant.u_min)  # another step in between
    np.testing.assert_array_equal(plant.step(x, u), first)


def test_the_nonlinearity_shows_away_from_the_operating_point():
    plant = cartpole()
    x = np.array([0.0, 0.6, 0.0, 0.0])  # the pole far from upright
    linear = plant.A @ x
    assert np.abs(plant.step(x, np.zeros(1)) - linear).max() > 1e-3


def test_a_fallen_pole_is_held_and_located():
    plant = cartpole()
    x = np.array([0.0, 0.2, 0.0, 2.0])  # falling fast
    states = [x]
    for _ in range(40):
        states.append(plant.step(states[-1], np.zeros(1)))
    states = np.array(states)
    k = left_region(plant, states)
    assert k is not None
    assert 0 < k < 40
    assert abs(states[k, 1]) > 0.8 >= abs(states[k - 1, 1])
    np.testing.assert_array_equal(states[k, 2:], 0.0)  # at rest where it fell
    np.testing.assert_array_equal(states[k:], np.broadcast_to(states[k], states[k:].shape))
    assert left_region(plant, states[:k]) is None
    batch = plant.step_batch(np.stack([states[k], states[0], states[k - 1]]), np.zeros((3, 1)))
    np.testing.assert_array_equal(batch, states[[k, 1, k]])  # the same in the batch


def test_names_units_and_boxes_come_from_the_mjcf():
    plant = cartpole()
    assert plant.state_names == ("cart", "pole", "cart_dot", "pole_dot")
    assert plant.state_units == ("m", "rad", "m/s", "rad/s")
    assert (plant.output_names, plant.output_units) == (("cart", "pole"), ("m", "rad"))
    assert (plant.input_names, plant.input_units) == (("force",), ("N",))
    np.testing.assert_array_equal(plant.u_max, [10.0])
    np.testing.assert_array_equal(plant.C, [[1, 0, 0, 0], [0, 1, 0, 0]])
    quad = planar_quadrotor()
    assert quad.input_names == ("thrust_left", "thrust_right")
    assert quad.output_names == ("x", "z")
    assert (quad.nx, quad.nu, quad.ny, quad.Ts) == (6, 2, 2, 0.05)


def test_a_model_that_does_not_fit_is_refused_with_the_reason(tmp_path):
    free = tmp_path / "free.xml"
    free.write_text(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody>"
        "<actuator/></mujoco>"
    )
    with pytest.raises(ValueError, match=r"nq = nv.*nq=7, nv=6"):
        MujocoPlant(free, substeps=1, outputs=("x",), x0_max=0.1)
    with pytest.raises(ValueError, match=r"outputs \['tip'\] are not among the states"):
        MujocoPlant(MODELS_DIR / "cartpole.xml", substeps=1, outputs=("tip",), x0_max=0.1)
    with pytest.raises(ValueError, match="no equilibrium"):
        MujocoPlant(MODELS_DIR / "cartpole.xml", substeps=1, outputs=("cart",), x0_max=0.1,
                    qpos_op=[0.0, 0.3])  # fmt: skip
    with pytest.raises(ValueError, match=r"missing\.xml"):
        MujocoPlant(tmp_path / "missing.xml", substeps=1, outputs=("x",), x0_max=0.1)
