"""The plant node on real rclpy: resets with reasons, lockstep with /clock, realtime misses, and
the record of every finished episode on /plant/episode."""

from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from prefmpc_common import names, qos
from prefmpc_msgs.msg import Control, Episode, PlantState
from prefmpc_msgs.srv import ResetEpisode
from prefmpc_plant.model import oscillating_masses
from prefmpc_plant.plant_node import PlantNode
from ros_helpers import spin_until

X0 = [0.1, -0.1, 0.2, 0.0, 0.05, -0.05]


class Probe:
    """A node standing in for the MPC: records states, clock and status; sends controls."""

    def __init__(self, context, executor):
        self.node = rclpy.create_node("probe", context=context)
        executor.add_node(self.node)
        self.states: list[PlantState] = []
        self.clock: list[Clock] = []
        self.status: list[DiagnosticStatus] = []
        self.episodes: list[Episode] = []
        self.node.create_subscription(
            Episode, names.EPISODE_TOPIC, self.episodes.append, qos.STREAM_QOS
        )
        self.node.create_subscription(
            PlantState, names.STATE_TOPIC, self.states.append, qos.STREAM_QOS
        )
        self.node.create_subscription(Clock, names.CLOCK_TOPIC, self.clock.append, qos.STREAM_QOS)
        self.node.create_subscription(
            DiagnosticStatus, names.PLANT_STATUS_TOPIC, self.status.append, qos.STREAM_QOS
        )
        self.control = self.node.create_publisher(Control, names.CONTROL_TOPIC, qos.STREAM_QOS)
        self.reset = self.node.create_client(ResetEpisode, names.RESET_SERVICE)

    def call_reset(self, executor, **fields) -> ResetEpisode.Response:
        spin_until(executor, self.reset.service_is_ready)
        spin_until(executor, lambda: self.control.get_subscription_count() > 0)
        future = self.reset.call_async(ResetEpisode.Request(**fields))
        spin_until(executor, future.done)
        return future.result()


def test_reset_refuses_bad_initial_states_with_a_reason_and_keeps_running(ros_context, executor):
    executor.add_node(PlantNode(context=ros_context))
    probe = Probe(ros_context, executor)
    wrong_size = probe.call_reset(executor, episode_id=1, x0=[0.0, 0.0])
    assert not wrong_size.accepted
    assert wrong_size.reason == "x0 must have 6 values, got 2"
    outside = probe.call_reset(executor, episode_id=1, x0=[0.5, 0, 0, 0, 0, 0])
    assert not outside.accepted
    assert "outside the initial-state box X0: x0[0]=0.5 not in [-0.2, 0.2]" in outside.reason
    ok = probe.call_reset(executor, episode_id=1, x0=X0)
    assert ok.accepted
    assert list(ok.initial.x) == X0


def test_lockstep_steps_once_per_control_and_publishes_clock(ros_context, executor):
    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("n_steps", value=3)])
    executor.add_node(plant)
    probe = Probe(ros_context, executor)
    assert probe.call_reset(executor, episode_id=4, x0=X0, purpose="pool c0_1 s3").accepted
    spin_until(executor, lambda: len(probe.states) == 1)
    model = oscillating_masses()
    x = np.array(X0)
    inputs = [[1.0, -1.0], [3.0, 0.5], [0.0, 0.25]]  # 3.0 saturates to 2.0
    for step, u in enumerate(inputs):
        stale = Control(episode_id=3, step=step, u=[9.0, 9.0])  # another episode: ignored
        probe.control.publish(stale)
        probe.control.publish(Control(episode_id=4, step=step, u=u, theta_version=7 + step))
        spin_until(executor, lambda n=step + 2: len(probe.states) == n)
        x = model.step(x, np.clip(u, -2.0, 2.0))
        np.testing.assert_array_equal(probe.states[-1].x, x)
    assert [s.step for s in probe.states] == [0, 1, 2, 3]
    assert {s.episode_id for s in probe.states} == {4}
    np.testing.assert_array_equal(probe.states[-1].y, model.output(x))
    spin_until(executor, lambda: len(probe.clock) == 4)
    stamps = [c.clock.sec + c.clock.nanosec * 1e-9 for c in probe.clock]
    np.testing.assert_allclose(stamps, [0.0, 0.2, 0.4, 0.6])
    spin_until(executor, lambda: any("done" in s.message for s in probe.status))
    spin_until(executor, lambda: probe.episodes)
    (episode,) = probe.episodes
    assert (episode.episode_id, episode.purpose, episode.steps) == (4, "pool c0_1 s3", 3)
    np.testing.assert_array_equal(np.reshape(episode.x, (4, 6)), [s.x for s in probe.states])
    np.testing.assert_array_equal(np.reshape(episode.u, (3, 2)), np.clip(inputs, -2.0, 2.0))
    assert list(episode.theta_versions) == [7, 8, 9]
    assert episode.missed_controls == 0


def test_realtime_holds_the_input_and_counts_missed_controls(ros_context, executor):
    overrides = [Parameter("mode", value="realtime"), Parameter("ts", value=0.05)]
    overrides.append(Parameter("n_steps", value=4))
    executor.add_node(PlantNode(context=ros_context, parameter_overrides=overrides))
    probe = Probe(ros_context, executor)
    assert probe.call_reset(executor, episode_id=1, x0=X0).accepted
    spin_until(executor, lambda: len(probe.states) == 5)  # nobody sends controls
    assert [s.step for s in probe.states] == [0, 1, 2, 3, 4]
    spin_until(executor, lambda: any("done" in s.message for s in probe.status))
    missed = [s for s in probe.status if s.message == "missed control"]
    assert [m.values[2].value for m in missed] == ["1", "2", "3", "4"]
    spin_until(executor, lambda: probe.episodes)
    assert probe.episodes[0].missed_controls == 4
    assert list(probe.episodes[0].theta_versions) == [0, 0, 0, 0]  # no control: zero input held
    np.testing.assert_array_equal(probe.episodes[0].u, np.zeros(8))


def test_a_fallen_pole_holds_its_state_and_is_reported(ros_context, executor):
    overrides = [Parameter("model", value="cartpole"), Parameter("n_steps", value=40)]
    executor.add_node(PlantNode(context=ros_context, parameter_overrides=overrides))
    probe = Probe(ros_context, executor)
    x0 = [0.0, 0.2, 0.0, 0.2]  # in X0, falling with no force
    assert probe.call_reset(executor, episode_id=1, x0=x0).accepted
    for step in range(40):
        spin_until(executor, lambda n=step + 1: len(probe.states) == n)
        probe.control.publish(Control(episode_id=1, step=step, u=[0.0], theta_version=1))
    spin_until(executor, lambda: probe.episodes)
    x = np.reshape(probe.episodes[0].x, (41, 4))
    left = [s for s in probe.status if "left the recoverable region" in s.message]
    assert len(left) == 1
    step = int({kv.key: kv.value for kv in left[0].values}["left_region_step"])
    assert abs(x[step, 1]) > 0.8 >= abs(x[step - 1, 1])
    np.testing.assert_array_equal(x[step:], np.broadcast_to(x[step], x[step:].shape))
    spin_until(executor, lambda: any("done" in s.message for s in probe.status))
    done = next(s for s in probe.status if "done" in s.message)
    assert {kv.key: kv.value for kv in done.values}["left_region_step"] == str(step)
    assert probe.episodes[0].steps == 40  # the episode keeps its length


def test_a_plant_step_that_fails_stops_the_episode_and_the_node_serves_on(ros_context, executor):
    overrides = [Parameter("model", value="plant_plugins:failing_cart")]
    overrides.append(Parameter("n_steps", value=20))
    executor.add_node(PlantNode(context=ros_context, parameter_overrides=overrides))
    probe = Probe(ros_context, executor)
    assert probe.call_reset(executor, episode_id=1, x0=[0.5, 0.5]).accepted

    def failed() -> bool:
        return any(s.level == DiagnosticStatus.ERROR for s in probe.status)

    for step in range(20):  # pushed on, the cart passes 1 m: its step raises
        spin_until(executor, lambda n=step + 1: len(probe.states) == n or failed())
        if failed():
            break
        probe.control.publish(Control(episode_id=1, step=step, u=[1.0], theta_version=1))
    spin_until(executor, failed)
    assert 5 < len(probe.states) < 20
    error = next(s for s in probe.status if s.level == DiagnosticStatus.ERROR)
    assert "plant step failed: plant 'cart_with_drag': its step raised FloatingPointError" in (
        error.message
    )
    assert not probe.episodes  # a lost episode: no record
    again = probe.call_reset(executor, episode_id=2, x0=[0.0, 0.0])
    assert again.accepted
