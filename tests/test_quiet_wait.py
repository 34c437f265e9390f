"""Waiting for a person is quiet: the real learner with the real human node never sends a query
again on a timer (however short `label_resend`), logs each wait once at INFO, and sends a query
again exactly when the human node restarted and so lost the request."""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter

from prefmpc_common import names, qos
from prefmpc_human.human_node import HumanNode
from prefmpc_learner.learner_node import LearnerNode
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_msgs.msg import PendingSet
from prefmpc_msgs.srv import Answer
from prefmpc_plant.plant_node import PlantNode
from ros_helpers import spin_until

SIZES = {"iterations": 1, "n_pool": 4, "n_initial": 2, "n_eval": 2, "n_controllers": 3}
THINKING = 1.0  # seconds the person looks at each pair: three times `label_resend`


class SlowPerson(Node):
    """Answers "first" to each query THINKING seconds after it appears on /prefmpc/pending,
    but none in `held` until released."""

    def __init__(self, **kwargs) -> None:
        super().__init__("slow_person", **kwargs)
        self.answer = self.create_client(Answer, names.ANSWER_SERVICE)
        self.create_subscription(PendingSet, names.PENDING_TOPIC, self.on_pending, qos.PENDING_QOS)
        self.scheduled: set[str] = set()
        self.held: set[str] = set()
        self.latest: PendingSet | None = None

    def on_pending(self, msg: PendingSet) -> None:
        self.latest = msg
        for query in msg.queries:
            if query.query_id not in self.scheduled and query.query_id not in self.held:
                self.scheduled.add(query.query_id)
                self.later(query.query_id)

    def later(self, query_id: str) -> None:
        def fire() -> None:
            timer.cancel()
            self.destroy_timer(timer)
            self.answer.call_async(Answer.Request(query_id=query_id, choice=Answer.Request.FIRST))

        timer = self.create_timer(THINKING, fire)

    def release(self, query_id: str) -> None:
        self.held.discard(query_id)
        self.scheduled.add(query_id)
        self.later(query_id)


def human(context, store) -> HumanNode:
    return HumanNode(
        context=context,
        parameter_overrides=[Parameter("store", value=str(store)), Parameter("web", value=False)],
    )


def graph(executor, context, tmp_path, person):
    params = {**SIZES, "label_resend": 0.3}
    learner = LearnerNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )
    labeller = human(context, tmp_path / "q.jsonl")
    for node in (PlantNode(context=context), MPCNode(context=context), labeller, person, learner):
        executor.add_node(node)
    return learner, labeller


def test_a_person_who_thinks_gets_each_query_once_and_the_log_says_it_once(
    executor, ros_context, tmp_path, capfd
):
    learner, _ = graph(executor, ros_context, tmp_path, SlowPerson(context=ros_context))
    spin_until(executor, learner.done.done, timeout=120)
    summary = learner.done.result()
    labels = summary["metrics"]["n_labels"]
    assert summary["counts"]["queries"] == summary["counts"]["labels"] == labels == 3
    log = capfd.readouterr().err
    assert log.count("waits for the labeller (it reports its pending queries") == labels
    assert "sending it again" not in log
    assert "WARN" not in "".join(line for line in log.splitlines() if "[learner]" in line)


def test_a_restarted_human_node_gets_the_query_again_at_once(
    executor, ros_context, tmp_path, capfd
):
    person = SlowPerson(context=ros_context)
    person.held.add("pool/seed0/pair0")
    learner, labeller = graph(executor, ros_context, tmp_path, person)
    first = "pool/seed0/pair0"
    spin_until(executor, lambda: first in labeller.waiting, timeout=60)
    session = labeller.session
    executor.remove_node(labeller)  # the node dies with the request it had
    labeller.destroy_node()
    labeller = human(ros_context, tmp_path / "q.jsonl")
    executor.add_node(labeller)
    assert labeller.session != session
    spin_until(executor, lambda: first in labeller.waiting, timeout=30)  # sent again
    person.release(first)
    spin_until(executor, learner.done.done, timeout=120)
    summary = learner.done.result()
    assert summary["counts"]["queries"] == summary["counts"]["labels"] + 1 == 4
    log = capfd.readouterr().err
    assert log.count(f"{first}: the labeller (session {labeller.session}) restarted") == 1
