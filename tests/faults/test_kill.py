"""SIGKILL of the learner in a `prefmpc run --processes`, twice per run at labels 2 and 6, each
time continued with `prefmpc run --resume OUT`: the run finishes, no durable label is lost or
asked again, and the final theta equals an undisturbed run's, bit for bit."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fault_helpers import TALLY, wait_for
from prefmpc_bringup.cli import main

SIZES = ["--iterations", "2", "--pool-size", "12", "--initial-size", "5", "--eval-states", "3",
         "--controllers", "4"]  # fmt: skip
KILL_AT = (2, 6)  # labels on disk when the learner is killed (the run has 5 + 2 = 7)


def assert_same_run_as(calm, out, labels) -> tuple[list[dict], list[dict]]:
    """The disturbed run in ``out`` ended like the undisturbed one in ``calm``: the same final
    theta bit for bit and the same labels of the same queries, in order; returns both runs'
    labels (disturbed, undisturbed)."""
    whole = json.loads((calm / "summary.json").read_text())
    final = json.loads((out / "summary.json").read_text())
    for name in "QRP":
        np.testing.assert_array_equal(final["theta"][name], whole["theta"][name])
    fields = ("query_id", "pair_id", "first", "second", "label")
    calm_labels = [json.loads(line) for line in (calm / "labels.jsonl").read_text().splitlines()]
    got = [json.loads(line) for line in labels.read_text().splitlines()]
    assert [[r[f] for f in fields] for r in got] == [[r[f] for f in fields] for r in calm_labels]
    return got, calm_labels


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def _node_pid(parent: int, executable: str) -> int | None:
    """The pid of the child of `parent` running the node executable (…/bin/<executable>)."""
    try:
        children = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
    except OSError:
        return None
    for child in map(int, children):
        try:
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(arg.decode().endswith(f"/{executable}") for arg in argv[:2]):
            return child
    return None


def _prefmpc(*argv: str, log: Path) -> subprocess.Popen:
    with log.open("a") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "prefmpc_bringup.cli", *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def _kill_learner_at(run: subprocess.Popen, labels: Path, count: int) -> int:
    """Wait for `count` durable labels, at least one of them from this run's learner, and
    SIGKILL the learner; the labels on disk then."""
    count = max(count, _lines(labels) + 1)
    deadline = time.monotonic() + 240
    while _lines(labels) < count:
        assert run.poll() is None, "the run ended before the kill"
        assert time.monotonic() < deadline, f"fewer than {count} labels in 240 s"
        time.sleep(0.02)
    pid = _node_pid(run.pid, "learner")
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    assert run.wait(timeout=120) == 1  # the run says the learner failed and how to go on
    return _lines(labels)


def test_a_killed_learner_resumed_twice_ends_as_the_undisturbed_run(tmp_path):
    calm = tmp_path / "calm"
    assert main(["run", "--out", str(calm), "--no-record", *SIZES]) == 0
    out, log = tmp_path / "killed", tmp_path / "killed.log"
    labels = out / "labels.jsonl"

    run = _prefmpc(
        "run", "--processes", "--max-restarts", "0", "--no-record", "--out", str(out), *SIZES,
        log=log,
    )  # fmt: skip
    on_disk = [_kill_learner_at(run, labels, KILL_AT[0])]
    run = _prefmpc("run", "--resume", str(out), log=log)
    on_disk.append(_kill_learner_at(run, labels, KILL_AT[1]))
    run = _prefmpc("run", "--resume", str(out), log=log)
    assert run.wait(timeout=300) == 0, log.read_text()[-3000:]
    text = log.read_text()
    assert text.count(f"continue it with: prefmpc run --resume {out}") == 2

    whole = json.loads((calm / "summary.json").read_text())
    final = json.loads((out / "summary.json").read_text())
    for name in "QRP":
        np.testing.assert_array_equal(final["theta"][name], whole["theta"][name])
    assert [h["pair_ids"] for h in final["history"]] == [h["pair_ids"] for h in whole["history"]]
    fields = ("query_id", "pair_id", "first", "second", "label")
    calm_labels = [json.loads(line) for line in (calm / "labels.jsonl").read_text().splitlines()]
    got = [json.loads(line) for line in labels.read_text().splitlines()]
    lost = len(calm_labels) - len(got)
    twice = len(got) - len({r["query_id"] for r in got})  # a label stored twice: asked again
    assert [[r[f] for f in fields] for r in got] == [[r[f] for f in fields] for r in calm_labels]
    assert final["counts"]["reused_labels"] == on_disk[-1]
    assert final["counts"]["queries"] == len(calm_labels) - on_disk[-1]
    TALLY["SIGKILL learner (--processes, --resume)"].update(
        {"injected": len(KILL_AT), "runs completed": 1, "labels lost": lost, "asked twice": twice}
    )


# durable labels at which each node is SIGKILLed in one supervised run (7 labels in all)
SCHEDULE = ((1, "plant"), (2, "mpc"), (3, "oracle"), (3, "recorder"), (4, "learner"),
            (5, "plant"), (6, "mpc"))  # fmt: skip


def test_supervised_nodes_killed_at_random_moments_the_run_goes_on(tmp_path):
    """One `prefmpc run --processes` (recorded) whose plant, MPC, oracle, recorder and learner
    are SIGKILLed, some twice, each at a random moment after a given label: the supervisor
    restarts them and the run finishes with the undisturbed run's final theta."""
    import random

    from rosbags.highlevel import AnyReader

    from prefmpc_analysis.recording import read as read_recording
    from prefmpc_bringup.typestore import prefmpc_typestore

    calm = tmp_path / "calm"
    assert main(["run", "--out", str(calm), "--no-record", *SIZES]) == 0
    out, log = tmp_path / "killed", tmp_path / "killed.log"
    labels = out / "labels.jsonl"
    rng = random.Random(13)
    quick = ["--set", "learner.episode_timeout=3.0", "--set", "learner.label_resend=1.0"]
    run = _prefmpc("run", "--processes", "--out", str(out), *SIZES, *quick, log=log)
    killed = []
    for count, node in SCHEDULE:
        deadline = time.monotonic() + 240
        while _lines(labels) < count:
            assert run.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, f"fewer than {count} labels in 240 s"
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 0.5))  # a random moment: an episode, a query, a fit
        pid = None
        while pid is None:  # (a node just restarted may not be there yet)
            assert run.poll() is None, log.read_text()[-3000:]
            pid = _node_pid(run.pid, node)
            time.sleep(0.02)
        os.kill(pid, signal.SIGKILL)
        killed.append(node)
        time.sleep(0.7)  # let the supervisor see this one before the next
    assert run.wait(timeout=300) == 0, log.read_text()[-3000:]
    text = log.read_text()
    assert text.count("exited (code -9); restart") == len(SCHEDULE)

    got, _ = assert_same_run_as(calm, out, labels)
    # the recordings before and after the recorder's restart are one complete OUT/bag now,
    # for prefmpc (every label in it) and rosbags; the parts are kept, the first one cut
    assert "recordings merged into" in text
    parts = out / "bag.parts"
    first, second = read_recording(parts / "bag"), read_recording(parts / "bag.restart1")
    assert first.truncated
    assert not second.truncated
    merged = read_recording(out / "bag")
    assert not merged.truncated
    assert len(merged.messages) == len(first.messages) + len(second.messages)
    with AnyReader([out / "bag"], default_typestore=prefmpc_typestore()) as reader:
        assert reader.message_count == len(merged.messages)
    report = tmp_path / "report"
    assert main(["report", str(out / "bag"), "--no-figures", "--out", str(report)]) == 0
    summary = json.loads((report / "report.json").read_text())
    assert summary["history"][-1]["n_labels"] == len(got)
    # Compare calls answered while the recorder was down are not in the bag (service events
    # are not replayed); the report then says how many, and the labels are in labels.jsonl
    lost = len(got) - summary["counts"]["labels"]
    assert lost >= 0
    assert (lost > 0) == any("no answered Compare call" in m for m in summary["missing"])
    for node in set(killed):
        TALLY[f"SIGKILL {node} (supervised)"].update(
            {"injected": killed.count(node), "runs completed": 1, "labels lost": 0,
             "asked twice": len(got) - len({r["query_id"] for r in got})}
        )  # fmt: skip


class ScriptedPerson:
    """A person at the labelling node: answers what /prefmpc/pending shows with the oracle's
    preference function (again when an answer got no reply: the node went down), and notes a
    query shown again after an answer to it was taken."""

    def __init__(self, context) -> None:
        import rclpy

        from prefmpc_common import names, qos
        from prefmpc_learner.labellers.paper import PreferenceFunction
        from prefmpc_learner.metrics import EPS
        from prefmpc_msgs.msg import PendingSet
        from prefmpc_msgs.srv import Answer
        from prefmpc_plant.model import DEFAULT_PLANT, make_plant

        self.node = rclpy.create_node("scripted_person", context=context)
        self.prefer = PreferenceFunction(make_plant(DEFAULT_PLANT, 0.0).C, EPS)
        self.answer = self.node.create_client(Answer, names.ANSWER_SERVICE)
        self.node.create_subscription(
            PendingSet, names.PENDING_TOPIC, self.on_pending, qos.PENDING_QOS
        )
        self.taken: set[str] = set()  # answers the node stored
        self.in_flight: dict[str, float] = {}  # query id -> when it was answered
        self.shown_again: list[str] = []  # queries pending again after their answer was taken
        self.Answer = Answer

    def on_pending(self, msg) -> None:
        from prefmpc_learner.messages import trajectory_from_message

        for query in msg.queries:
            qid = query.query_id
            if qid in self.taken:
                self.shown_again.append(qid)
                continue
            if time.monotonic() - self.in_flight.get(qid, -1e9) < 2.0:
                continue
            if not self.answer.service_is_ready():
                continue
            better = self.prefer.compare(
                trajectory_from_message(query.first), trajectory_from_message(query.second)
            )
            choice = self.Answer.Request.FIRST if better else self.Answer.Request.SECOND
            self.in_flight[qid] = time.monotonic()
            future = self.answer.call_async(self.Answer.Request(query_id=qid, choice=choice))
            future.add_done_callback(lambda f, q=qid: self.on_reply(q, f))

    def on_reply(self, query_id: str, future) -> None:
        reply = future.result()
        self.in_flight.pop(query_id, None)
        if reply.accepted or reply.reason.startswith("already answered"):
            self.taken.add(query_id)


def test_a_human_node_killed_while_a_person_labels_loses_and_repeats_nothing(
    ros_context, executor, tmp_path
):
    """The labelling node SIGKILLed three times while a (scripted) person answers on it: its
    restarts resume the pending queries, the learner resends what it lost, the person answers
    every query once, and the labels and final theta equal the oracle's run."""
    calm = tmp_path / "calm"
    assert main(["run", "--out", str(calm), "--no-record", *SIZES]) == 0
    person = ScriptedPerson(ros_context)
    executor.add_node(person.node)
    out, log = tmp_path / "human", tmp_path / "human.log"
    labels = out / "labels.jsonl"
    run = _prefmpc(
        "run", "--processes", "--labeler", "human", "--no-record", "--out", str(out), *SIZES,
        "--set", "human.web=false", "--set", "learner.label_resend=1.0", log=log,
    )  # fmt: skip
    for count in (1, 3, 5):
        deadline = time.monotonic() + 240
        while _lines(labels) < count:
            assert run.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, f"fewer than {count} labels in 240 s"
            executor.spin_once(timeout_sec=0.02)
        pid = None
        while pid is None:
            executor.spin_once(timeout_sec=0.02)
            pid = _node_pid(run.pid, "human")
        os.kill(pid, signal.SIGKILL)
        wait_for(executor, lambda: False, timeout=0.7)  # the supervisor sees it
    deadline = time.monotonic() + 300
    while run.poll() is None:
        assert time.monotonic() < deadline, log.read_text()[-3000:]
        executor.spin_once(timeout_sec=0.02)
    assert run.returncode == 0, log.read_text()[-3000:]
    assert log.read_text().count("human exited (code -9); restart") == 3

    got, calm_labels = assert_same_run_as(calm, out, labels)
    # every label is the person's (an answer stored just before a kill may have lost its reply)
    assert person.taken <= {r["query_id"] for r in got}
    assert {r["answered_by"] for r in got} == {"human:service"}
    assert person.shown_again == []  # no answered query was put before the person again
    TALLY["SIGKILL human (supervised, a person labelling)"].update(
        {"injected": 3, "runs completed": 1, "labels lost": len(calm_labels) - len(got),
         "asked twice": len(person.shown_again)}
    )  # fmt: skip
