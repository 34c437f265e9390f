"""The durable pending set: answers validated, stored before they count, replayed on restart."""

from __future__ import annotations

import json

import pytest

from prefmpc_human.pending import AnswerRejectedError, PendingStore, Query, WithdrawRejectedError


def _query(query_id: str) -> Query:
    return Query(query_id, {"x": [1.0]}, {"x": [2.0]}, received=100.0)


def test_answer_moves_a_query_from_pending_to_answered(tmp_path):
    store = PendingStore(tmp_path / "q.jsonl")
    assert store.add(_query("a")) is None
    assert list(store.pending) == ["a"]
    answer = store.answer("a", "second", "close call", "human:web")
    assert (answer.choice, answer.comment, answer.answered_by) == (
        "second",
        "close call",
        "human:web",
    )
    assert answer.latency > 0.0
    assert store.pending == {}
    assert store.answered["a"] == answer


def test_an_answered_query_is_answered_at_once_when_asked_again(tmp_path):
    store = PendingStore(tmp_path / "q.jsonl")
    store.add(_query("a"))
    first = store.answer("a", "tie")
    assert store.add(_query("a")) == first
    assert store.pending == {}


@pytest.mark.parametrize(
    ("query_id", "choice", "reason"),
    [
        ("nope", "first", "unknown query id 'nope'"),
        ("done", "first", "already answered: 'done' was 'second'"),
        ("a", "maybe", "invalid choice 'maybe'"),
    ],
)
def test_bad_answers_are_rejected_with_the_reason(tmp_path, query_id, choice, reason):
    store = PendingStore(tmp_path / "q.jsonl")
    store.add(_query("a"))
    store.add(_query("done"))
    store.answer("done", "second")
    lines = (tmp_path / "q.jsonl").read_text().count("\n")
    with pytest.raises(AnswerRejectedError, match=reason):
        store.answer(query_id, choice)
    assert (tmp_path / "q.jsonl").read_text().count("\n") == lines  # nothing written
    assert list(store.pending) == ["a"]


def test_restart_resumes_pending_and_answered_from_the_file(tmp_path):
    path = tmp_path / "q.jsonl"
    store = PendingStore(path)
    for query_id in ("a", "b", "c"):
        store.add(_query(query_id))
    store.answer("b", "first", "b wins")
    store.answer("c", "skip")
    again = PendingStore(path)
    assert list(again.pending) == ["a"]
    assert again.pending["a"].first == {"x": [1.0]}
    assert again.answered["b"].comment == "b wins"
    assert again.skips == 1
    assert again.add(_query("b")).choice == "first"  # never asked again
    assert again.add(_query("c")) is None  # a skipped query may be asked again
    assert list(again.pending) == ["a", "c"]


def test_each_event_is_one_json_line_and_a_damaged_last_line_is_skipped(tmp_path):
    path = tmp_path / "q.jsonl"
    store = PendingStore(path)
    store.add(_query("a"))
    store.answer("a", "first")
    events = [json.loads(line)["event"] for line in path.read_text().splitlines()]
    assert events == ["query", "answer"]
    with path.open("a") as f:
        f.write('{"event": "query", "query_')  # a crash in the middle of a write
    with pytest.warns(UserWarning, match="damaged"):
        again = PendingStore(path)
    assert list(again.answered) == ["a"]


def test_a_withdrawal_takes_back_a_standing_answer_durably(tmp_path):
    path = tmp_path / "q.jsonl"
    store = PendingStore(path)
    for query_id in ("a", "b"):
        store.add(_query(query_id))
    store.answer("a", "first")
    store.answer("b", "second")
    assert store.last_standing() == "b"
    withdrawal = store.withdraw("b", "human:web", "misclick", "b/r1")
    assert (withdrawal.requested_by, withdrawal.comment, withdrawal.requery_id) == (
        "human:web",
        "misclick",
        "b/r1",
    )
    assert list(store.answered) == ["a"]
    assert store.last_standing() == "a"
    answer, stored = store.withdrawn["b"]
    assert (answer.choice, stored.requery_id) == ("second", "b/r1")
    again = PendingStore(path)  # replayed from the file
    assert list(again.answered) == ["a"]
    assert again.withdrawn["b"][1].comment == "misclick"
    with pytest.raises(AnswerRejectedError, match="withdrawn: 'b' is asked again as 'b/r1'"):
        again.answer("b", "first")


@pytest.mark.parametrize(
    ("query_id", "reason"),
    [
        ("nope", "unknown query id 'nope': no answer to withdraw"),
        ("p", "not answered yet: 'p' is pending"),
        ("w", "already withdrawn: 'w' (asked again as 'w/r1')"),
        ("s", "unknown query id 's'"),  # a skip answers nothing
    ],
)
def test_a_withdrawal_without_a_standing_answer_is_refused_with_the_reason(
    tmp_path, query_id, reason
):
    store = PendingStore(tmp_path / "q.jsonl")
    for qid in ("p", "w", "s"):
        store.add(_query(qid))
    store.answer("w", "tie")
    store.withdraw("w", "human:web", requery_id="w/r1")
    store.answer("s", "skip")
    lines = (tmp_path / "q.jsonl").read_text().count("\n")
    with pytest.raises(WithdrawRejectedError) as refused:
        store.withdraw(query_id, "human:web")
    assert str(refused.value).startswith(reason)
    assert (tmp_path / "q.jsonl").read_text().count("\n") == lines  # nothing written
