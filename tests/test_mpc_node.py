"""The MPC node on real rclpy: latched theta, controls equal the core MPC, bad thetas rejected."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus

from prefmpc_common import names, qos
from prefmpc_mpc.messages import theta_message
from prefmpc_mpc.mpc import MPC
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_mpc.theta import Theta
from prefmpc_msgs.msg import Control, ObjectiveParams, PlantState
from prefmpc_plant.model import oscillating_masses
from ros_helpers import spin_until

THETA = Theta.diagonal([10.0] * 3 + [1.0] * 3, [0.1, 0.1], [20.0] * 6)
X = [0.15, -0.1, 0.2, 0.05, 0.0, -0.05]


class Probe:
    """Stands in for the learner and the plant: publishes thetas and states, records the rest."""

    def __init__(self, context, executor):
        self.node = rclpy.create_node("probe", context=context)
        executor.add_node(self.node)
        self.controls: list[Control] = []
        self.acks: list[DiagnosticStatus] = []
        self.node.create_subscription(
            Control, names.CONTROL_TOPIC, self.controls.append, qos.STREAM_QOS
        )
        self.node.create_subscription(
            DiagnosticStatus, names.THETA_STATUS_TOPIC, self.acks.append, qos.LATCHED_QOS
        )
        self.theta = self.node.create_publisher(ObjectiveParams, names.THETA_TOPIC, qos.LATCHED_QOS)
        self.state = self.node.create_publisher(PlantState, names.STATE_TOPIC, qos.STREAM_QOS)

    def control_for(self, executor, episode_id, step, x=X, horizon=30) -> Control:
        spin_until(executor, lambda: self.state.get_subscription_count() > 0)
        count = len(self.controls)
        self.state.publish(PlantState(episode_id=episode_id, step=step, horizon=horizon, x=x))
        spin_until(executor, lambda: len(self.controls) > count)
        return self.controls[-1]

    def ack_for(self, executor, version) -> DiagnosticStatus:
        spin_until(executor, lambda: any(a.values[0].value == str(version) for a in self.acks))
        return next(a for a in self.acks if a.values[0].value == str(version))


@pytest.fixture
def probe(ros_context, executor):
    return Probe(ros_context, executor)


def test_no_theta_gives_zero_input_with_a_status(ros_context, executor, probe):
    executor.add_node(MPCNode(context=ros_context))
    control = probe.control_for(executor, episode_id=1, step=0)
    assert control.solver_status == Control.STATUS_NO_THETA
    assert list(control.u) == [0.0, 0.0]
    assert control.theta_version == 0


def test_a_late_mpc_gets_the_latched_theta_and_matches_the_core(ros_context, executor, probe):
    probe.theta.publish(theta_message(THETA, 1, strategy="manual"))
    executor.add_node(MPCNode(context=ros_context))  # starts after theta was published
    assert probe.ack_for(executor, 1).message == "accepted"
    control = probe.control_for(executor, episode_id=1, step=0)
    expected = MPC(oscillating_masses(), THETA).solve(np.array(X))
    np.testing.assert_array_equal(control.u, expected.u)
    assert control.theta_version == 1
    assert control.solver_status == Control.STATUS_SOLVED
    assert control.iterations == expected.iterations
    assert control.solve_time > 0
    assert (control.episode_id, control.step) == (1, 0)


def test_invalid_thetas_are_rejected_with_reasons_and_the_last_valid_stays(
    ros_context, executor, probe
):
    executor.add_node(MPCNode(context=ros_context))
    probe.theta.publish(theta_message(THETA, 2))
    assert probe.ack_for(executor, 2).message == "accepted"
    # Theta is latched with depth 1 (only the newest matters): publish one at a time, as the
    # learner does, waiting for each acknowledgement.
    not_psd = theta_message(Theta.diagonal([-1.0] + [1.0] * 5, [0.1, 0.1]), 3)
    wrong_size = theta_message(THETA, 4)
    wrong_size.q = wrong_size.q[:-1]
    rejected = []
    for msg in (not_psd, wrong_size):
        probe.theta.publish(msg)
        rejected.append(probe.ack_for(executor, msg.version))
    probe.theta.publish(theta_message(THETA, 2))  # stale version
    assert all(a.level == DiagnosticStatus.ERROR for a in rejected)
    assert "Q" in rejected[0].message
    assert "PSD" in rejected[0].message or "semidefinite" in rejected[0].message
    assert "flat Q must have 6*6 = 36 entries, got 35" in rejected[1].message
    spin_until(executor, lambda: any("not newer" in a.message for a in probe.acks))
    control = probe.control_for(executor, episode_id=1, step=0)
    assert control.theta_version == 2
    assert np.all(np.isfinite(control.u))


def test_the_final_state_of_an_episode_gets_no_control(ros_context, executor, probe):
    executor.add_node(MPCNode(context=ros_context))
    probe.theta.publish(theta_message(THETA, 1))
    probe.ack_for(executor, 1)
    probe.control_for(executor, episode_id=1, step=1, horizon=2)
    probe.state.publish(PlantState(episode_id=1, step=2, horizon=2, x=X))
    with pytest.raises(AssertionError, match="not met"):
        spin_until(executor, lambda: len(probe.controls) > 1, timeout=0.5)
