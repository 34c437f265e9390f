"""Terminal mode (plot and prompt, no rclpy) and `prefmpc label` against a running human node."""

from __future__ import annotations

import argparse
import io
import queue
import threading

from human_helpers import Learner, Spinner, human_node
from prefmpc_human import label_cli
from prefmpc_human.frontends import InboxWithdrawal, LabelView
from prefmpc_human.terminal import TerminalPrompt, render
from prefmpc_msgs.srv import Compare
from ros_helpers import spin_until

STATE = {
    "current": {
        "query_id": "q7",
        "first": {
            "controller": "c_a",
            "theta_version": 1,
            "y": [[0.2, 0.1, 0.0]],
            "norm": [0.2, 0.1, 0.0],
            "u": [[1, 0]],
        },
        "second": {
            "controller": "c_b",
            "theta_version": 2,
            "y": [[0.2, 0.2, 0.1]],
            "norm": [0.2, 0.2, 0.1],
            "u": [[2, 1]],
        },
    },
    "labeller": {"name": "human", "band": {"kind": "norm", "eps": 0.05, "caption": "settled"}},
    "last_answer": "q6",
    "counts": {"pending": 1, "answered": 3, "skips": 0, "budget": 0},
    "eps": 0.05,
    "u_min": [-2.0],
    "u_max": [2.0],
}


def test_render_draws_both_sides_with_the_labellers_band():
    text = render(STATE, width=100, height=30)
    assert "left c_a: positions y, ||y||_2 <= 0.05" in text
    assert "right c_b: inputs u, limits" in text
    per_output = {**STATE, "labeller": {"band": {"kind": "per_output", "eps": 0.1}}}
    assert "left c_a: positions y, |y_i| <= 0.1" in render(per_output, width=100, height=30)
    bare = render({**STATE, "labeller": {"band": None}}, width=100, height=30)
    assert "left c_a: positions y (no band)" in bare


def test_the_prompt_takes_back_the_last_answer_or_any_by_its_id():
    page, inbox, out = LabelView(), queue.SimpleQueue(), io.StringIO()
    lines = iter(["u misclick", "w q2 changed my mind"])

    def read(_prompt: str) -> str:
        line = next(lines, None)
        if line is None:
            raise EOFError
        return line

    prompt = TerminalPrompt(page, inbox, read=read, out=out)
    page.publish(STATE)
    thread = threading.Thread(target=prompt.run, daemon=True)
    thread.start()
    for query_id, comment, verdict in (
        ("q6", "misclick", (True, "q6/r1")),
        ("q2", "changed my mind", (False, "unknown query id 'q2'")),
    ):
        item = inbox.get(timeout=10)
        assert isinstance(item, InboxWithdrawal)
        assert (item.query_id, item.comment, item.source) == (query_id, comment, "human:terminal")
        item.verdict.set_result(verdict)
    thread.join(timeout=10)
    assert "withdrawn: q6 (asked again as q6/r1)" in out.getvalue()
    assert "not withdrawn: unknown query id 'q2'" in out.getvalue()


def test_the_prompt_sends_the_typed_choice_and_comment_to_the_node_queue():
    page, inbox, out = LabelView(), queue.SimpleQueue(), io.StringIO()
    lines = iter(["?", "r too slow on the left"])

    def read(_prompt: str) -> str:
        line = next(lines, None)
        if line is None:
            raise EOFError  # stdin closed: the prompt ends
        return line

    prompt = TerminalPrompt(page, inbox, read=read, out=out)
    page.publish(STATE)
    thread = threading.Thread(target=prompt.run, daemon=True)
    thread.start()
    item = inbox.get(timeout=10)
    assert (item.query_id, item.choice, item.comment, item.source) == (
        "q7",
        "second",
        "too slow on the left",
        "human:terminal",
    )
    assert "[t] tie" in out.getvalue()  # "?" was not a choice: the help was shown again
    item.verdict.set_result((True, ""))
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert "stored" in out.getvalue()


def _label_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    label_cli.add_arguments(parser)
    return parser.parse_args(argv)


def test_prefmpc_label_answers_lists_and_reports_refusals(executor, ros_context, tmp_path, capsys):
    human, learner = human_node(ros_context, tmp_path / "q.jsonl"), Learner(ros_context)
    executor.add_node(human)
    executor.add_node(learner)
    spin_until(executor, learner.compare.service_is_ready)
    future = learner.ask("cli-q")
    spin_until(executor, lambda: "cli-q" in human.store.pending)
    with Spinner(executor):
        assert label_cli.main(_label_args("--list")) == 0  # a late subscriber: the latest set
        assert capsys.readouterr().out == "1 pending, 0 answered, 0 skipped\ncli-q\tc_a vs c_b\n"
        assert label_cli.main(_label_args("cli-q", "first", "--comment", "cli")) == 0
        assert label_cli.main(_label_args("cli-q", "second")) == 1
        assert "refused: already answered" in capsys.readouterr().err
        assert label_cli.main(_label_args("--list")) == 0
        assert capsys.readouterr().out == (
            "0 pending, 1 answered, 0 skipped\n"
            "answers that stand (newest last; --withdraw takes one back): cli-q\n"
        )
        assert label_cli.main(_label_args("--withdraw", "cli-q", "--comment", "oops")) == 0
        assert "withdrawn: cli-q; its pair is asked again as cli-q/r1" in capsys.readouterr().out
        learner.refusal = "already withdrawn: 'cli-q'"
        assert label_cli.main(_label_args("--withdraw", "cli-q")) == 1
        assert "refused: already withdrawn" in capsys.readouterr().err
    spin_until(executor, future.done)
    assert [(r.query_id, r.comment, r.requested_by) for r in learner.withdrawals] == [
        ("cli-q", "oops", "human:cli"),
        ("cli-q", "", "human:cli"),
    ]
    response = future.result()
    assert (response.preferred, response.answered_by, response.comment) == (
        Compare.Response.PREFER_FIRST,
        "human:service",
        "cli",
    )
