"""The MPC node under solver trouble: OSQP stopped by its iteration limit, thetas whose QP is
badly scaled, and a QP that OSQP cannot solve at all. The fallback is defined and reported in
the control's status: the best iterate clipped to the box (STATUS_MAX_ITER), or the shifted
previous plan, saturated, else zero (STATUS_FAILED, "(fallback)"); never a non-finite u, never
one outside the box, and every control answers the state it was asked for."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter

from fault_helpers import PLANT, THETA, X0, Probe, assert_control_ok, tally, wait_for
from prefmpc_common import names, qos
from prefmpc_mpc.messages import theta_message
from prefmpc_mpc.mpc import MPC
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_mpc.theta import Theta
from prefmpc_msgs.msg import Control, ObjectiveParams, PlantState

STATES = [X0, [0.2, -0.2, 0.2, 0.05, -0.05, 0.05], [-0.15, 0.1, 0.0, 0.0, 0.05, -0.05]]


class MPCUnderTest:
    """An MPC node with `params`, a theta published, and one call per state."""

    def __init__(self, context, executor, theta: Theta, **params) -> None:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = MPCNode(context=context, parameter_overrides=overrides)
        executor.add_node(self.node)
        self.probe, self.executor = Probe(context, executor), executor
        theta_pub = self.probe.publisher(ObjectiveParams, names.THETA_TOPIC, qos.LATCHED_QOS)
        theta_pub.publish(theta_message(theta, 1))
        assert wait_for(executor, lambda: self.probe.theta_acks)
        assert self.probe.theta_acks[-1].message == "accepted"
        self.state_pub = self.probe.publisher(PlantState, names.STATE_TOPIC, qos.STREAM_QOS)

    def control(self, episode_id: int, step: int, x) -> Control:
        count = len(self.probe.controls)
        self.state_pub.publish(PlantState(episode_id=episode_id, step=step, horizon=30, x=x))
        assert wait_for(self.executor, lambda: len(self.probe.controls) > count)
        control = self.probe.controls[-1]
        assert (control.episode_id, control.step) == (episode_id, step)  # never a stale one
        assert_control_ok(control)
        return control


def test_osqp_stopped_by_max_iter_gives_the_clipped_iterate_as_max_iter(ros_context, executor):
    mpc = MPCUnderTest(ros_context, executor, THETA, max_iter=1)
    core = MPC(PLANT, THETA, 30, max_iter=1)  # the same law, outside ROS
    statuses = []
    for episode, x in enumerate(STATES, 1):
        core.reset()
        for step in range(3):
            control = mpc.control(episode, step, x)
            expected = core.solve(np.asarray(x))
            np.testing.assert_array_equal(control.u, expected.u)
            statuses.append(control.solver_status)
            if control.solver_status == Control.STATUS_MAX_ITER:
                assert control.solver_status_text == "maximum iterations reached"
                assert control.iterations == 1
            tally("mpc: OSQP max_iter reached", "fallback reported")
    assert statuses.count(Control.STATUS_MAX_ITER) >= len(statuses) // 2


@pytest.mark.parametrize(
    "theta",
    [
        Theta.diagonal([1e8] * 6, [1e-8] * 2, [1e8] * 6),
        Theta.diagonal([1e-8] * 6, [1e8] * 2, [1e-8] * 6),
        Theta.diagonal([1e6, 1e-6, 1e6, 1e-6, 1e3, 1e-3], [1e-2, 1e2], [1e-6] * 6),
        Theta.diagonal([1e12] * 6, [1e-12] * 2, [1e12] * 6),
    ],
    ids=["Q-huge-R-tiny", "Q-tiny-R-huge", "mixed", "extreme"],
)
def test_a_badly_scaled_theta_gives_defined_controls(ros_context, executor, theta):
    mpc = MPCUnderTest(ros_context, executor, theta, max_iter=50)
    for episode, x in enumerate(STATES, 1):
        for step in range(3):
            mpc.control(episode, step, x)  # finite, in the box, status defined
            tally("mpc: badly scaled theta", "fallback reported")


def test_an_unsolvable_qp_falls_back_to_the_shifted_plan_then_recovers(ros_context, executor):
    mpc = MPCUnderTest(ros_context, executor, THETA)
    first = mpc.control(1, 0, X0)
    assert first.solver_status == Control.STATUS_SOLVED
    core = MPC(PLANT, THETA, 30)
    plan = core.solve(np.asarray(X0)).u_seq
    # a finite state whose QP data overflow: OSQP finds no usable solution
    absurd = [1e300] * 6
    fallback = mpc.control(1, 1, absurd)
    assert fallback.solver_status == Control.STATUS_FAILED
    assert fallback.solver_status_text.endswith("(fallback)")
    np.testing.assert_array_equal(fallback.u, np.clip(plan[1], PLANT.u_min, PLANT.u_max))
    tally("mpc: unsolvable QP", "fallback reported")
    # no plan to shift at an episode's first tick: zero
    cold = mpc.control(2, 0, absurd)
    assert cold.solver_status == Control.STATUS_FAILED
    np.testing.assert_array_equal(cold.u, np.zeros(2))
    tally("mpc: unsolvable QP", "fallback reported")
    # the solver is not left broken: the next good state is solved as before
    again = mpc.control(3, 0, X0)
    assert again.solver_status == Control.STATUS_SOLVED
    np.testing.assert_array_equal(again.u, first.u)
