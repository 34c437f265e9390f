"""EpisodeRunner: resets are validated, inputs saturate, time and misses are counted."""

import numpy as np
import pytest

from prefmpc_plant.episode import EpisodeError, EpisodeRunner
from prefmpc_plant.model import oscillating_masses


@pytest.fixture
def runner():
    return EpisodeRunner(oscillating_masses(), default_steps=3)


def test_episode_advances_with_the_plant_model_and_ends_after_its_steps(runner):
    x0 = np.array([0.1, -0.2, 0.05, 0.0, 0.01, -0.05])
    runner.start(1, x0)
    assert (runner.active, runner.step, runner.n_steps) == (True, 0, 3)
    u = np.array([0.5, -1.0])
    x1 = runner.advance(u)
    np.testing.assert_array_equal(x1, runner.plant.A @ x0 + runner.plant.B @ u)
    runner.advance(u)
    runner.advance(u)
    assert not runner.active
    assert runner.sim_time == pytest.approx(3 * 0.2)
    with pytest.raises(EpisodeError, match="no active episode"):
        runner.advance(u)


def test_the_episode_record_holds_states_applied_inputs_and_theta_versions(runner):
    x0 = np.array([0.1, -0.2, 0.05, 0.0, 0.01, -0.05])
    runner.start(1, x0, purpose="evaluation c0_2 e1")
    runner.advance([5.0, 0.0], theta_version=3)  # saturates to 2.0
    runner.advance_holding()  # realtime miss: holds u and its version
    runner.advance([0.0, -0.5], theta_version=4)
    np.testing.assert_array_equal(runner.inputs, [[2.0, 0.0], [2.0, 0.0], [0.0, -0.5]])
    assert runner.versions.tolist() == [3, 3, 4]
    assert runner.purpose == "evaluation c0_2 e1"
    x = [x0]
    for u in runner.inputs:
        x.append(runner.plant.step(x[-1], u))
    np.testing.assert_array_equal(runner.states, x)


def test_inputs_saturate_to_the_box_and_bad_inputs_are_refused(runner):
    runner.start(1, np.zeros(6))
    np.testing.assert_array_equal(runner.applied_input([5.0, -9.0]), [2.0, -2.0])
    with pytest.raises(EpisodeError, match="u must have 2 values, got 3"):
        runner.applied_input([0.0, 0.0, 0.0])
    with pytest.raises(EpisodeError, match="non-finite"):
        runner.applied_input([np.nan, 0.0])


@pytest.mark.parametrize(
    ("episode_id", "x0", "reason"),
    [
        (0, np.zeros(6), "episode_id must be >= 1"),
        (1, np.zeros(5), "x0 must have 6 values, got 5"),
        (1, np.array([0.3, 0, 0, 0, 0, 0.0]), r"x0\[0\]=0.3 not in \[-0.2, 0.2\]"),
        (1, np.array([np.inf, 0, 0, 0, 0, 0.0]), "non-finite"),
    ],
)
def test_reset_refuses_with_a_reason(runner, episode_id, x0, reason):
    with pytest.raises(EpisodeError, match=reason):
        runner.start(episode_id, x0)
    assert runner.episode_id == 0


def test_an_episode_too_long_to_keep_in_memory_is_refused(runner):
    with pytest.raises(EpisodeError, match=r"must be in \[0, 100000\]"):
        runner.start(1, np.zeros(6), n_steps=2**32 - 1)  # a uint32 from a reset request
    assert runner.episode_id == 0


def test_a_reused_episode_id_is_refused_and_time_is_monotone_across_episodes(runner):
    runner.start(1, np.zeros(6), n_steps=2)
    runner.advance(np.zeros(2))
    with pytest.raises(EpisodeError, match="already started"):
        runner.start(1, np.zeros(6))
    runner.start(2, np.zeros(6))
    assert runner.total_steps == 1
    runner.advance_holding()
    assert runner.missed == 1
    assert runner.total_steps == 2
