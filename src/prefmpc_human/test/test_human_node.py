"""The human node on a SingleThreadedExecutor: queries wait for a person, answers reach the
learner, bad answers are refused with the reason, and restarts lose and repeat nothing."""

from __future__ import annotations

import concurrent.futures
import time

import pytest
from rclpy.node import Node

from human_helpers import Learner, cartpole_request, compare_request, human_node
from prefmpc_common import names, qos
from prefmpc_human.frontends import InboxWithdrawal
from prefmpc_msgs.msg import LabellerDescription, LearnerProgress, LearnerStatus, PendingSet
from prefmpc_msgs.srv import Answer, Compare
from ros_helpers import spin_until


def _result(executor, future):
    spin_until(executor, future.done)
    return future.result()


@pytest.fixture
def graph_nodes(executor, ros_context, tmp_path):
    human, learner = human_node(ros_context, tmp_path / "q.jsonl"), Learner(ros_context)
    for node in (human, learner):
        executor.add_node(node)
    spin_until(executor, lambda: learner.compare.service_is_ready())
    return human, learner


def test_many_queries_wait_and_each_answer_reaches_its_request(executor, graph_nodes):
    human, learner = graph_nodes
    seen: list[PendingSet] = []
    learner.create_subscription(PendingSet, names.PENDING_TOPIC, seen.append, qos.PENDING_QOS)
    futures = {qid: learner.ask(qid) for qid in ("q1", "q2", "q3")}
    spin_until(executor, lambda: len(human.store.pending) == 3)
    spin_until(executor, lambda: seen and seen[-1].pending_count == 3)
    assert not any(f.done() for f in futures.values())  # waiting for a person, not blocked
    last = seen[-1]
    assert [q.query_id for q in last.queries] == ["q1", "q2", "q3"]
    assert (last.pending_count, last.answered_count) == (3, 0)
    assert last.queries[2].first.controller == "c_a"
    assert last.queries[2].second.controller == "c_b"

    for qid, choice in (("q2", Answer.Request.SECOND), ("q1", Answer.Request.TIE)):
        reply = _result(executor, learner.reply(qid, choice, f"why {qid}"))
        assert (reply.accepted, reply.reason) == (True, "")
    assert _result(executor, futures["q2"]).preferred == Compare.Response.PREFER_SECOND
    tie = _result(executor, futures["q1"])
    assert (tie.preferred, tie.answered_by, tie.comment) == (
        Compare.Response.TIE,
        "human:service",
        "why q1",
    )
    assert not futures["q3"].done()
    assert list(human.store.pending) == ["q3"]


@pytest.mark.parametrize(
    ("query_id", "choice", "reason"),
    [
        ("unknown", Answer.Request.FIRST, "unknown query id 'unknown'"),
        ("q", Answer.Request.FIRST, "already answered: 'q' was 'second'"),
        ("p", 7, "invalid choice '7'"),
    ],
)
def test_a_bad_answer_is_refused_with_a_clear_reason(
    executor, graph_nodes, query_id, choice, reason
):
    human, learner = graph_nodes
    answered, pending = learner.ask("q"), learner.ask("p")
    spin_until(executor, lambda: len(human.store.pending) == 2)
    assert _result(executor, learner.reply("q", Answer.Request.SECOND)).accepted
    assert _result(executor, answered).preferred == Compare.Response.PREFER_SECOND
    reply = _result(executor, learner.reply(query_id, choice))
    assert not reply.accepted
    assert reply.reason.startswith(reason)
    assert list(human.store.pending) == ["p"]
    assert not pending.done()


def test_a_skip_answers_skipped_and_the_query_may_be_asked_again(executor, graph_nodes):
    human, learner = graph_nodes
    future = learner.ask("q")
    spin_until(executor, lambda: "q" in human.store.pending)
    assert _result(executor, learner.reply("q", Answer.Request.SKIP)).accepted
    assert _result(executor, future).preferred == Compare.Response.SKIPPED
    again = learner.ask("q")
    spin_until(executor, lambda: "q" in human.store.pending)
    assert _result(executor, learner.reply("q", Answer.Request.FIRST)).accepted
    assert _result(executor, again).preferred == Compare.Response.PREFER_FIRST


def test_a_malformed_request_is_answered_skipped_and_not_stored(executor, graph_nodes):
    human, learner = graph_nodes
    request = compare_request("bad")
    request.second.x0 = [9.0] * len(request.second.x0)
    response = _result(executor, learner.compare.call_async(request))
    assert response.preferred == Compare.Response.SKIPPED
    assert "x0" in response.comment
    assert human.store.pending == {}


def test_restart_resumes_pending_and_never_asks_an_answered_query(executor, ros_context, tmp_path):
    store = tmp_path / "q.jsonl"
    human, learner = human_node(ros_context, store), Learner(ros_context)
    executor.add_node(human)
    executor.add_node(learner)
    spin_until(executor, learner.compare.service_is_ready)
    for qid in ("a", "b", "c"):
        learner.ask(qid)
    spin_until(executor, lambda: len(human.store.pending) == 3)
    assert _result(executor, learner.reply("a", Answer.Request.FIRST, "before")).accepted

    executor.remove_node(human)  # the human node stops with b and c pending, a answered
    human.destroy_node()
    human = human_node(ros_context, store)
    executor.add_node(human)
    assert list(human.store.pending) == ["b", "c"]
    assert list(human.store.answered) == ["a"]
    spin_until(executor, lambda: learner.answer.service_is_ready())
    # answered while no learner waits for it (the old request died with the old node)
    assert _result(executor, learner.reply("b", Answer.Request.SECOND)).accepted

    # the learner (restarted) asks everything again: a and b at once from the store, c waits
    again = {qid: learner.ask(qid) for qid in ("a", "b", "c")}
    a, b = _result(executor, again["a"]), _result(executor, again["b"])
    assert (a.preferred, a.comment) == (Compare.Response.PREFER_FIRST, "before")
    assert b.preferred == Compare.Response.PREFER_SECOND
    spin_until(executor, lambda: "c" in human.waiting)
    assert not again["c"].done()
    assert list(human.store.pending) == ["c"]
    assert _result(executor, learner.reply("c", Answer.Request.TIE)).accepted
    assert _result(executor, again["c"]).preferred == Compare.Response.TIE
    assert sorted(human.store.answered) == ["a", "b", "c"]


def _late_subscriber(executor, context) -> PendingSet:
    """What a subscriber that starts now gets on /prefmpc/pending: one message, the latest."""
    late = Node("late_subscriber", context=context)
    executor.add_node(late)
    seen: list[PendingSet] = []
    late.create_subscription(PendingSet, names.PENDING_TOPIC, seen.append, qos.PENDING_QOS)
    try:
        spin_until(executor, lambda: seen)
        end = time.monotonic() + 0.3  # nothing older follows the latest
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        assert len(seen) == 1
        return seen[0]
    finally:
        executor.remove_node(late)
        late.destroy_node()


def test_a_late_subscriber_gets_the_current_pending_set_only(executor, graph_nodes, ros_context):
    human, learner = graph_nodes
    empty = _late_subscriber(executor, ros_context)  # before any query: a set, empty
    assert (list(empty.queries), empty.pending_count, empty.answered_count) == ([], 0, 0)
    futures = {qid: learner.ask(qid) for qid in ("a", "b", "c", "d")}
    spin_until(executor, lambda: len(human.store.pending) == 4)
    for qid, choice in (("b", Answer.Request.FIRST), ("a", Answer.Request.SKIP)):
        assert _result(executor, learner.reply(qid, choice)).accepted
    spin_until(executor, futures["a"].done)
    now = _late_subscriber(executor, ros_context)
    assert [q.query_id for q in now.queries] == ["c", "d"]  # answered and skipped ones are gone
    assert (now.pending_count, now.answered_count, now.skip_count) == (2, 1, 1)
    assert now.revision == human.pending_revision
    assert now.queries[0].first == compare_request("c").first
    # answering what the late subscriber shows is accepted
    for query in now.queries:
        assert _result(executor, learner.reply(query.query_id, Answer.Request.TIE)).accepted
    done = _late_subscriber(executor, ros_context)
    assert (list(done.queries), done.pending_count, done.answered_count) == ([], 0, 3)


def _withdraw_from_page(executor, human, query_id: str) -> tuple[bool, str]:
    """A withdrawal as the page and the terminal send it (through the node's inbox)."""
    verdict: concurrent.futures.Future = concurrent.futures.Future()
    human.inbox.put(InboxWithdrawal(query_id, "oops", "human:web", verdict))
    spin_until(executor, verdict.done)
    return verdict.result()


def test_a_withdrawal_goes_to_the_learner_and_is_stored_once_it_took_it(executor, graph_nodes):
    human, learner = graph_nodes
    spin_until(executor, learner.withdraw.service_is_ready)
    spin_until(executor, human.withdraw_client.service_is_ready)
    future = learner.ask("q")
    spin_until(executor, lambda: "q" in human.store.pending)
    assert _result(executor, learner.reply("q", Answer.Request.FIRST)).accepted
    spin_until(executor, future.done)
    assert human.page.get()["last_answer"] == "q"

    learner.refusal = "too late: the learner has fitted for the last time"
    assert _withdraw_from_page(executor, human, "q") == (False, learner.refusal)
    assert list(human.store.answered) == ["q"]  # refused by the learner: nothing stored

    learner.refusal = ""
    assert _withdraw_from_page(executor, human, "q") == (True, "q/r1")
    [_, second] = learner.withdrawals
    assert (second.query_id, second.comment, second.requested_by) == ("q", "oops", "human:web")
    assert human.store.answered == {}
    assert human.store.withdrawn["q"][1].requery_id == "q/r1"
    state = human.page.get()
    assert state["last_answer"] is None
    assert [(a["query_id"], a["withdrawn"], a["requery_id"]) for a in state["answered"]] == [
        ("q", True, "q/r1")
    ]
    # refused by this node, the learner is not asked: already withdrawn, never answered
    assert _withdraw_from_page(executor, human, "q") == (
        False,
        "already withdrawn: 'q' (asked again as 'q/r1')",
    )
    assert _withdraw_from_page(executor, human, "never")[1].startswith("unknown query id")
    assert len(learner.withdrawals) == 2
    # the old id is not asked again: the learner asks the pair as q/r1
    stale = _result(executor, learner.ask("q"))
    assert stale.preferred == Compare.Response.SKIPPED
    assert "ask 'q/r1' instead" in stale.comment


def test_a_withdrawal_the_learner_lists_is_stored_here_too(executor, graph_nodes):
    """One made with `prefmpc label --withdraw`, or while this node was down."""
    human, learner = graph_nodes
    future = learner.ask("q")
    spin_until(executor, lambda: "q" in human.store.pending)
    assert _result(executor, learner.reply("q", Answer.Request.SECOND)).accepted
    spin_until(executor, future.done)
    progress = learner.create_publisher(
        LearnerProgress, names.LEARNER_PROGRESS_TOPIC, qos.LATCHED_QOS
    )
    progress.publish(
        LearnerProgress(withdrawn=["q", "unknown-here"], requery_ids=["q/r1", "u/r1"], done=False)
    )
    spin_until(executor, lambda: "q" in human.store.withdrawn)
    assert human.store.withdrawn["q"][1].requested_by == "learner"
    assert human.store.withdrawn["q"][1].requery_id == "q/r1"
    assert human.page.get()["progress"]["withdrawn"] == ["q", "unknown-here"]


def test_the_pending_set_names_the_session_and_the_queries_a_request_waits_for(
    executor, ros_context, tmp_path
):
    """What the learner watches instead of a timer: a restarted node has a new session, and
    the queries it replayed from its store have no request waiting."""
    store = tmp_path / "q.jsonl"
    human, learner = human_node(ros_context, store), Learner(ros_context)
    seen: list[PendingSet] = []
    learner.create_subscription(PendingSet, names.PENDING_TOPIC, seen.append, qos.PENDING_QOS)
    for node in (human, learner):
        executor.add_node(node)
    spin_until(executor, learner.compare.service_is_ready)
    learner.ask("a")
    spin_until(executor, lambda: seen and seen[-1].pending_count == 1)
    first = seen[-1]
    assert (first.session, [q.waiting for q in first.queries]) == (human.session, [True])

    executor.remove_node(human)
    human.destroy_node()
    human = human_node(ros_context, store)
    executor.add_node(human)
    spin_until(executor, lambda: seen[-1].session == human.session)
    assert human.session != first.session
    assert [(q.query_id, q.waiting) for q in seen[-1].queries] == [("a", False)]
    again = learner.ask("a")  # the learner sends it again: now a request waits
    spin_until(executor, lambda: seen[-1].queries and seen[-1].queries[0].waiting)
    assert _result(executor, learner.reply("a", Answer.Request.FIRST)).accepted
    assert _result(executor, again).preferred == Compare.Response.PREFER_FIRST
    assert list(seen[-1].answered_ids) == ["a"]


def test_the_status_says_no_evaluation_before_the_first(executor, graph_nodes):
    human, learner = graph_nodes
    status = learner.create_publisher(LearnerStatus, names.LEARNER_STATUS_TOPIC, qos.LATCHED_QOS)
    status.publish(LearnerStatus(state=LearnerStatus.STATE_QUERYING, iterations=20))
    spin_until(executor, lambda: human.status is not None)
    assert (human.status["eval_mean"], human.status["eval_max"]) == (None, None)
    status.publish(
        LearnerStatus(
            state=LearnerStatus.STATE_TRAINING,
            eval_settling_times=[4.0, 6.0],
            eval_mean_settling_time=5.0,
            eval_max_settling_time=6.0,
        )
    )
    spin_until(executor, lambda: human.status["eval_mean"] == 5.0)
    assert (human.status["eval_max"], human.status["eval_states"]) == (6.0, 2)


def test_the_page_gets_the_labellers_band_and_the_node_publishes_its_description(
    executor, ros_context, tmp_path
):
    seen: list[LabellerDescription] = []
    listener = Node("listener", context=ros_context)
    listener.create_subscription(
        LabellerDescription, names.LABELLER_TOPIC, seen.append, qos.LATCHED_QOS
    )
    executor.add_node(listener)
    human = human_node(ros_context, tmp_path / "a.jsonl", eps=0.1)
    executor.add_node(human)
    spin_until(executor, lambda: seen)
    assert (seen[0].name, seen[0].band_kind, seen[0].band_eps) == ("human", "norm", 0.1)
    assert "||y||_2 <= 0.1" in seen[0].band_caption
    assert human.page.get()["labeller"]["band"] == {
        "kind": "norm",
        "eps": 0.1,
        "caption": seen[0].band_caption,
    }
    bare = human_node(ros_context, tmp_path / "b.jsonl", guide="none")
    try:
        assert bare.page.get()["labeller"]["band"] is None
    finally:
        bare.destroy_node()


def test_the_page_names_each_output_and_input_and_marks_a_fallen_run(executor, ros_context,
                                                                     tmp_path):  # fmt: skip
    """Any plant: the page gets its outputs' and inputs' names and units, and the step where a
    run left the recoverable region (a fallen pole), from the plant."""
    human = human_node(ros_context, tmp_path / "q.jsonl", model="cartpole")
    learner = Learner(ros_context)
    for node in (human, learner):
        executor.add_node(node)
    spin_until(executor, lambda: learner.compare.service_is_ready())
    learner.compare.call_async(cartpole_request("q"))
    spin_until(executor, lambda: "q" in human.store.pending)
    state = human.page_state()
    assert state["outputs"] == [["cart", "m"], ["pole", "rad"]]
    assert state["inputs"] == [["force", "N"]]
    fell = state["current"]["first"]["left_region_step"]
    assert 0 < fell < 30
    assert state["current"]["second"]["left_region_step"] is None
    assert len(state["current"]["first"]["y"]) == 2  # one series per output
