"""Tests of prefmpc_learner.fit.features: the blocks of a run's profile, by hand."""

import numpy as np
import pytest

from prefmpc_learner.fit.features import POOL, PROFILE_FLOOR, ProfileLayout, hat_basis
from prefmpc_learner.trajectory import Trajectory


def test_the_totals_are_the_log_energy_of_outputs_then_inputs():
    x = np.zeros((4, 2))
    x[:, 0] = [2.0, 1.0, 0.5, 0.0]
    u = np.array([[3.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    layout = ProfileLayout(3, 1, 1)
    got = layout.of_trajectories([Trajectory(x=x, u=u)], C)[0]
    expected = np.log(np.array([4.0, 1.0, 0.25, 0.0, 9.0, 0.0, 1.0]) + PROFILE_FLOOR)
    np.testing.assert_allclose(got[layout.columns(("output", "input"))], expected, rtol=1e-14)
    # one output and one input: no per-component blocks, they would repeat the totals
    assert layout.blocks == ("output", "input", "rate", "overshoot")


def test_hats_pool_every_step_once():
    H = hat_basis(31, POOL)
    np.testing.assert_allclose(H.sum(axis=1), 1.0)
    assert ProfileLayout(3, 2, 2).pool == 3  # one hat per step for short runs
    assert (hat_basis(3, 3).sum(axis=0) > 0).all()
    assert H[0, 0] == 1.0
    assert H[-1, -1] == 1.0
    assert np.all(H >= 0.0)
    # a block's pooled columns are weighted means: a constant block pools to that constant
    layout = ProfileLayout(30, 2, 2)
    prof = layout.profiles(np.ones((1, 31, 2)), np.ones((1, 30, 2)))[0]
    np.testing.assert_allclose(prof[layout.columns(("outputs",))], np.log(1.0 + PROFILE_FLOOR))


@pytest.mark.parametrize("n_steps", [6, 30])
def test_each_block_reads_what_it_says(n_steps):
    layout = ProfileLayout(n_steps, 2, 2)
    assert layout.width == n_steps + 1 + n_steps + 4 * POOL + POOL + 2 * POOL
    y = np.zeros((1, n_steps + 1, 2))
    y[0, :, 0] = 1.0  # output 1 never settles, output 2 is at the target
    y[0, 2, 1] = -0.5  # output 2 crosses below the target once, from 0: no overshoot (sign 0)
    u = np.zeros((1, n_steps, 2))
    u[0, 0, 1] = 2.0  # input 2 kicks once: its rate is large at t = 0 and t = 1
    prof = layout.profiles(y, u)[0]

    def block(name):
        return prof[layout.columns((name,))]

    floor = np.log(PROFILE_FLOOR)
    outputs = block("outputs").reshape(2, POOL)
    np.testing.assert_allclose(outputs[0], 0.0, atol=1e-11)  # log(1 + floor)
    assert outputs[1].min() == pytest.approx(floor)  # at the target but for one blip
    assert outputs[1].max() > floor
    inputs = block("inputs").reshape(2, POOL)
    np.testing.assert_allclose(inputs[0], floor)  # input 1 never moves
    assert inputs[1, 0] > floor  # input 2's kick is early
    rate = block("rate")
    assert rate[0] > rate[-1]
    np.testing.assert_allclose(block("overshoot"), floor)
    # a run from y0 = 1 that crosses to -0.3: overshoot of output 1, pooled where it happens
    y[0, :, 0] = np.where(np.arange(n_steps + 1) < n_steps // 2, 1.0, -0.3)
    over = layout.profiles(y, u)[0][layout.columns(("overshoot",))].reshape(2, POOL)
    assert over[0, -1] == pytest.approx(np.log(0.09 + PROFILE_FLOOR))
    np.testing.assert_allclose(over[0, 0], floor)


def test_columns_and_the_monotone_mask_follow_the_layout():
    layout = ProfileLayout(10, 3, 2)
    every = layout.columns(layout.blocks)
    np.testing.assert_array_equal(every, np.arange(layout.width))
    mono = layout.monotone(layout.blocks)
    assert mono.size == layout.width
    assert mono[layout.columns(("output",))].all()
    assert not mono[layout.columns(("input", "inputs", "rate"))].any()
    assert mono[layout.columns(("outputs", "overshoot"))].all()
