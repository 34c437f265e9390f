"""The oracle node on real rclpy: the paper's preference, noisy teachers, malformed queries, other
labellers by name and import path, and labellers that fail."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from prefmpc_common import names
from prefmpc_learner.messages import trajectory_message
from prefmpc_learner.oracle_node import OracleNode
from prefmpc_learner.trajectory import Trajectory
from prefmpc_msgs.srv import Compare
from ros_helpers import spin_until

N = 5
X0 = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])


def trajectory(settle_at: int, u_max: float) -> Trajectory:
    """A trajectory whose positions leave the 0.05 band until step `settle_at`."""
    x = np.zeros((N + 1, 6))
    x[:settle_at, 0] = 0.1
    x[0] = X0
    u = np.full((N, 2), u_max)
    return Trajectory(x=x, u=u, controller="test")


def ask(context, executor, first, second, query_id="q1") -> Compare.Response:
    node = rclpy.create_node("asker", context=context)
    executor.add_node(node)
    client = node.create_client(Compare, names.COMPARE_SERVICE)
    spin_until(executor, client.service_is_ready)
    future = client.call_async(Compare.Request(query_id=query_id, first=first, second=second))
    spin_until(executor, future.done)
    executor.remove_node(node)
    node.destroy_node()
    return future.result()


def test_shorter_settling_wins_and_equal_settling_prefers_smaller_input(ros_context, executor):
    executor.add_node(OracleNode(context=ros_context))
    fast, slow = trajectory(2, 1.0), trajectory(4, 0.5)
    answer = ask(ros_context, executor, trajectory_message(slow), trajectory_message(fast))
    assert answer.preferred == Compare.Response.PREFER_SECOND
    assert answer.answered_by == "oracle"
    gentle, hard = trajectory(3, 0.5), trajectory(3, 1.5)
    answer = ask(ros_context, executor, trajectory_message(gentle), trajectory_message(hard))
    assert answer.preferred == Compare.Response.PREFER_FIRST


def test_a_flipping_teacher_flips(ros_context, executor):
    params = [Parameter("flip_prob", value=1.0), Parameter("seed", value=3)]
    executor.add_node(OracleNode(context=ros_context, parameter_overrides=params))
    fast, slow = trajectory(2, 1.0), trajectory(4, 0.5)
    answer = ask(ros_context, executor, trajectory_message(fast), trajectory_message(slow))
    assert answer.preferred == Compare.Response.PREFER_SECOND
    assert answer.answered_by == "oracle:noisy"


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (lambda m: setattr(m, "x", m.x[:-1]), "x has 35 values; nx=6, nu=2, steps=5 need 36"),
        (lambda m: setattr(m, "u", [float("nan")] * 10), "non-finite"),
        (lambda m: setattr(m, "x0", [0.2] + [0.0] * 5), "x0 differs from the first row of x"),
    ],
)
def test_a_malformed_query_is_skipped_with_the_reason(ros_context, executor, damage, reason):
    executor.add_node(OracleNode(context=ros_context))
    bad = trajectory_message(trajectory(2, 1.0))
    damage(bad)
    answer = ask(ros_context, executor, bad, trajectory_message(trajectory(3, 1.0)))
    assert answer.preferred == Compare.Response.SKIPPED
    assert reason in answer.comment
    # The node keeps serving.
    good = ask(
        ros_context,
        executor,
        trajectory_message(trajectory(2, 1.0)),
        trajectory_message(trajectory(3, 1.0)),
        query_id="q2",
    )
    assert good.preferred == Compare.Response.PREFER_FIRST


def test_a_labeller_by_name_with_its_options(ros_context, executor):
    params = [Parameter("labeller", value="output_settling"),
              Parameter("labeller_options", value="{output: p2}"),
              Parameter("n_steps", value=N)]  # fmt: skip
    executor.add_node(OracleNode(context=ros_context, parameter_overrides=params))
    # p2 (the second mass) never leaves the band in either: the smaller max |u| wins
    gentle, hard = trajectory(2, 0.5), trajectory(4, 1.5)
    answer = ask(ros_context, executor, trajectory_message(hard), trajectory_message(gentle))
    assert answer.preferred == Compare.Response.PREFER_SECOND
    assert answer.answered_by == "oracle:output_settling"
    tie = ask(ros_context, executor, trajectory_message(gentle), trajectory_message(gentle), "q2")
    assert tie.preferred == Compare.Response.TIE


@pytest.mark.parametrize(
    ("failure", "reason"),
    [
        ("raise", "raised RuntimeError: the user's code broke"),
        ("none", "returned None, not a label"),
        ("two", "returned 2, not a label"),
        ("nan", "returned nan, not a label"),
        ("text", "returned 'first', not a label"),
        ("hang", "no answer within 0.3 s"),
    ],
)
def test_a_failing_labeller_is_skipped_with_the_reason_and_the_node_keeps_serving(
    ros_context, executor, failure, reason
):
    params = [
        Parameter("labeller", value="labeller_helpers:first_fails"),
        Parameter("labeller_options", value=f"{{failure: {failure}, answer: 0.0}}"),
        Parameter("labeller_timeout", value=0.3),
    ]
    executor.add_node(OracleNode(context=ros_context, parameter_overrides=params))
    first, second = trajectory_message(trajectory(2, 1.0)), trajectory_message(trajectory(3, 1.0))
    answer = ask(ros_context, executor, first, second, query_id="q1")
    assert answer.preferred == Compare.Response.SKIPPED
    assert answer.comment.startswith("labeller failed: labeller 'labeller_helpers:first_fails' "
                                     "on query 'q1': ")  # fmt: skip
    assert reason in answer.comment
    again = ask(ros_context, executor, first, second, query_id="q2")
    assert again.preferred == Compare.Response.PREFER_SECOND


@pytest.mark.parametrize("flip", [0.0, 0.2])
def test_the_oracle_describes_its_rule_and_band_on_the_labeller_topic(ros_context, executor, flip):
    from prefmpc_common import qos
    from prefmpc_msgs.msg import LabellerDescription

    listener = rclpy.create_node("listener", context=ros_context)
    seen: list[LabellerDescription] = []
    listener.create_subscription(
        LabellerDescription, names.LABELLER_TOPIC, seen.append, qos.LATCHED_QOS
    )
    params = [Parameter("eps", value=0.08), Parameter("flip_prob", value=flip)]
    for node in (listener, OracleNode(context=ros_context, parameter_overrides=params)):
        executor.add_node(node)
    spin_until(executor, lambda: seen)
    assert (seen[0].name, seen[0].band_kind, seen[0].band_eps) == ("paper", "norm", 0.08)
    assert "||y||_2 <= 0.08" in seen[0].band_caption  # the norm of y, not each output
