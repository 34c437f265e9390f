"""Withdrawals through the graph: /prefmpc/withdraw on the real learner, with a scripted person
that answers like the paper's rule and takes answers back. A withdrawal is stored before the
reply, the pair is asked again under a new id and refitted, a withdrawal sent while the learner
refits loses nothing, refusals say why, and a resumed run that replays the withdrawals ends
bit for bit as the uninterrupted one."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from prefmpc_common import names
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.learner_node import LearnerNode
from prefmpc_learner.messages import trajectory_from_message
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_msgs.srv import Compare, Withdraw
from prefmpc_plant.model import oscillating_masses
from prefmpc_plant.plant_node import PlantNode
from ros_helpers import spin_until

SIZES = {"iterations": 2, "n_pool": 8, "n_initial": 4, "n_eval": 2, "n_controllers": 3}
ORACLE = PreferenceFunction(oscillating_masses().C)
BASE = "pool/seed0/pair"


class ScriptedPerson(Node):
    """Answers like the paper's rule (the other way for a pair asked again) and, right after
    answering query Q, withdraws the answer to `script[Q]` (again while the learner says it
    is not answered yet); keeps every reply."""

    def __init__(self, script: dict[str, str], **kwargs) -> None:
        super().__init__("scripted_person", **kwargs)
        self.script = dict(script)
        self.create_service(Compare, names.COMPARE_SERVICE, self.on_compare)
        self.client = self.create_client(Withdraw, names.WITHDRAW_SERVICE)
        self.asked: list[str] = []
        self.replies: dict[str, Withdraw.Response] = {}

    def on_compare(self, request: Compare.Request, response: Compare.Response):
        self.asked.append(request.query_id)
        first, second = (trajectory_from_message(t) for t in (request.first, request.second))
        better = ORACLE(first, second) != ("/r" in request.query_id)
        response.preferred = Compare.Response.PREFER_FIRST if better else 1
        response.answered_by = "scripted"
        if (target := self.script.pop(request.query_id, None)) is not None:
            self.after(0.001, lambda: self.withdraw(target))  # as the response leaves
        return response

    def after(self, seconds: float, action) -> None:
        def fire() -> None:
            timer.cancel()
            self.destroy_timer(timer)
            action()

        timer = self.create_timer(seconds, fire)

    def withdraw(self, query_id: str) -> None:
        request = Withdraw.Request(query_id=query_id, requested_by="human:test")

        def done(future) -> None:
            reply = future.result()
            if not reply.accepted and reply.reason.startswith("not answered yet"):
                self.after(0.05, lambda: self.withdraw(query_id))
            else:
                self.replies[query_id] = reply

        self.client.call_async(request).add_done_callback(done)

    def ask(self, executor, query_id: str) -> Withdraw.Response:
        future = self.client.call_async(Withdraw.Request(query_id=query_id, requested_by="t"))
        spin_until(executor, future.done)
        return future.result()


def run(executor, context, out: Path, script: dict[str, str], resume: bool = False):
    params = {**SIZES, "output_dir": str(out), "resume": resume}
    learner = LearnerNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )
    person = ScriptedPerson(script, context=context)
    nodes = [PlantNode(context=context), MPCNode(context=context), person, learner]
    for node in nodes:
        executor.add_node(node)
    spin_until(executor, learner.done.done, timeout=240)
    return learner, person, learner.done.result()


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "labels.jsonl").read_text().splitlines()]


# D^0 is pairs 0-3: right after its last answer (the learner fits then) pair 3 is withdrawn,
# racing with the fit; later pair 1's, while the learner waits for round 2's pair
SCRIPT = {f"{BASE}3": f"{BASE}3", f"{BASE}3/r1": f"{BASE}1"}


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The uninterrupted run with the script's withdrawals."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    out = tmp_path_factory.mktemp("whole")
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:  # the nodes are gone before the tests run (one of them starts another graph)
        _, person, summary = run(executor, context, out, SCRIPT)
        refusals = {
            qid: person.ask(executor, qid).reason
            for qid in (f"{BASE}3", "pool/seed9/pair0", f"{BASE}0")
        }
        asked, replies = list(person.asked), dict(person.replies)
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
    return out, summary, asked, replies, refusals


def test_a_withdrawal_racing_with_the_refit_is_taken_and_the_pair_asked_again(whole):
    out, summary, asked, replies, _ = whole
    race, later = replies[f"{BASE}3"], replies[f"{BASE}1"]
    assert (race.accepted, race.requery_id) == (True, f"{BASE}3/r1")
    assert (later.accepted, later.requery_id) == (True, f"{BASE}1/r1")
    # each query asked once: D^0, pair 3 again (round 1, with round 1's pick), pair 1 again
    assert len(asked) == len(set(asked)) == SIZES["n_initial"] + SIZES["iterations"] + 2
    assert asked.index(f"{BASE}3/r1") > asked.index(f"{BASE}3")
    assert [w["round"] for w in summary["withdrawals"]] == [1, 2]
    assert [w["query_id"] for w in summary["withdrawals"]] == [f"{BASE}3", f"{BASE}1"]
    # the history: every fit used D^0's four pairs and one more per round, nothing lost
    assert [h["n_labels"] for h in summary["history"]] == [4, 5, 6]
    log = records(out)
    events = [r.get("event", "label") for r in log]
    assert events.count("withdraw") == 2
    assert events.count("label") == len(asked)
    assert summary["counts"]["labels"] == len(asked)


def test_refusals_say_why(whole):
    *_, refusals = whole
    assert refusals[f"{BASE}3"] == f"already withdrawn: '{BASE}3' (asked again as '{BASE}3/r1')"
    assert refusals["pool/seed9/pair0"].startswith(
        "unknown query id 'pool/seed9/pair0': not a label of this run (pool, seed 0"
    )
    assert refusals["pool/seed9/pair0"].endswith("an earlier run's cannot be withdrawn")
    # the run is over: nothing would be fitted again
    assert refusals[f"{BASE}0"] == (
        "the run has had its last label round: nothing would be fitted again"
    )


def test_a_resumed_run_replays_answers_and_withdrawals_and_ends_as_the_whole_run(
    whole, executor, ros_context, tmp_path
):
    out, summary, *_ = whole
    lines = (out / "labels.jsonl").read_text().splitlines(keepends=True)
    first = next(i for i, r in enumerate(records(out)) if r.get("event") == "withdraw")
    kept = first + 2  # the race's withdrawal and the answer after it: pair 1's comes later
    died = tmp_path / "died"
    died.mkdir()
    (died / "labels.jsonl").write_text("".join(lines[:kept]))
    shutil.copy(out / "labels.jsonl", tmp_path / "whole.jsonl")
    rest = {q: w for q, w in SCRIPT.items() if q == f"{BASE}3/r1"}  # its trigger comes later
    _, person, resumed = run(executor, ros_context, died, rest, resume=True)
    for name in "QRP":
        np.testing.assert_array_equal(resumed["theta"][name], summary["theta"][name])
    assert resumed["history"] == summary["history"]
    assert [w["query_id"] for w in resumed["withdrawals"]] == [f"{BASE}3", f"{BASE}1"]
    assert resumed["counts"]["replayed_withdrawals"] == 1
    assert resumed["counts"]["reused_labels"] == kept - 1
    assert len(person.asked) == len(lines) - kept - 1  # the rest, less pair 1's withdrawal
