"""A labeller that loses a request (as a restarted human node does) still gets it again: the
learner resends an unanswered query after `label_resend` seconds, with the same query id."""

from __future__ import annotations

from collections import Counter

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from prefmpc_common import names
from prefmpc_learner.learner_node import LearnerNode
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_msgs.srv import Compare
from prefmpc_plant.plant_node import PlantNode
from ros_helpers import spin_until


class ForgetfulLabeller(Node):
    """Never answers the first request of a query; answers "first" to every later one."""

    def __init__(self, **kwargs) -> None:
        super().__init__("forgetful", **kwargs)
        self.seen: Counter[str] = Counter()
        # Reentrant: a request awaiting forever must not hold back the next one.
        self.create_service(
            Compare, names.COMPARE_SERVICE, self.on_compare, callback_group=ReentrantCallbackGroup()
        )

    async def on_compare(self, request, response):
        self.seen[request.query_id] += 1
        if self.seen[request.query_id] == 1:
            await Future()  # lost: never answered
        response.preferred = Compare.Response.PREFER_FIRST
        response.answered_by = "forgetful"
        return response


def test_unanswered_queries_are_sent_again_and_the_run_completes(ros_context, executor):
    sizes = {"iterations": 1, "n_pool": 4, "n_initial": 2, "n_eval": 2, "n_controllers": 3}
    params = [Parameter(k, value=v) for k, v in {**sizes, "label_resend": 0.3}.items()]
    labeller = ForgetfulLabeller(context=ros_context)
    learner = LearnerNode(context=ros_context, parameter_overrides=params)
    for node in (PlantNode(context=ros_context), MPCNode(context=ros_context), labeller, learner):
        executor.add_node(node)
    spin_until(executor, learner.done.done, timeout=120)
    summary = learner.done.result()
    assert summary["metrics"]["n_labels"] == 3
    assert set(labeller.seen.values()) == {2}  # each query: lost once, answered on the resend
    assert summary["counts"]["queries"] == 6
