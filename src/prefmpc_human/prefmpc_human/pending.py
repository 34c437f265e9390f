"""The human node's durable record of queries and answers (JSON lines, fsync), without rclpy.

Every event is one line: a query that arrived (with both trajectories, so a restarted node can
show it again) or an answer. Replaying the log gives the pending set and the answered ones, so a
restart of the human node or of the learner loses nothing and never asks an answered query again.
A skip is logged too but answers nothing: the query leaves the pending set, and the learner may
ask it again.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from prefmpc_common.durable_log import DurableLog, DurableLogError

# The choices of prefmpc_msgs/srv/Answer, in the order of its constants FIRST..SKIP.
CHOICES = ("first", "second", "tie", "skip")
FINAL_CHOICES = ("first", "second", "tie")
MAX_QUERY_ID = 256  # characters of a query id
MAX_COMMENT = 1000  # characters of a comment


class AnswerRejectedError(ValueError):
    """An answer that was not stored; the text is the reason given back to the person."""


@dataclass
class Query:
    """A pair waiting for a person: trajectories as plain dicts (the Trajectory fields)."""

    query_id: str
    first: dict[str, Any]
    second: dict[str, Any]
    received: float = field(default_factory=time.time)


@dataclass
class Answer:
    """A person's stored choice for one query."""

    query_id: str
    choice: str
    comment: str = ""
    answered_by: str = "human"
    answered_at: float = field(default_factory=time.time)
    latency: float = 0.0  # seconds from the query's arrival to the answer


class PendingStore:
    """Pending and answered queries, replayed from and appended to `path` (one JSON per line)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._log = DurableLog(self.path)
        self.pending: dict[str, Query] = {}
        self.answered: dict[str, Answer] = {}
        self.skips = 0
        for record in self._log.load():
            self._apply(record)

    def add(self, query: Query) -> Answer | None:
        """Take a query: its stored answer if it was answered, else None (pending, durably)."""
        if query.query_id in self.answered:
            return self.answered[query.query_id]
        if query.query_id not in self.pending:
            self._write({"event": "query", **asdict(query)})
        return None

    def answer(
        self, query_id: str, choice: str, comment: str = "", answered_by: str = "human"
    ) -> Answer:
        """Store a choice durably before returning it; AnswerRejectedError says why not."""
        if choice not in CHOICES:
            raise AnswerRejectedError(f"invalid choice {choice!r}: use one of {', '.join(CHOICES)}")
        if len(comment) > MAX_COMMENT:
            raise AnswerRejectedError(f"comment over {MAX_COMMENT} characters ({len(comment)})")
        if query_id in self.answered:
            earlier = self.answered[query_id]
            raise AnswerRejectedError(f"already answered: {query_id!r} was {earlier.choice!r}")
        if query_id not in self.pending:
            raise AnswerRejectedError(f"unknown query id {query_id!r}")
        received = self.pending[query_id].received
        now = time.time()
        answer = Answer(query_id, choice, comment, answered_by, now, max(now - received, 0.0))
        try:
            self._write({"event": "answer", **asdict(answer)})
        except DurableLogError as exc:
            raise AnswerRejectedError(f"not stored: {exc.strerror}; answer again") from exc
        return answer

    def _apply(self, record: dict[str, Any]) -> None:
        event = record.pop("event", None)
        if event == "query":
            self.pending[record["query_id"]] = Query(**record)
        elif event == "answer":
            answer = Answer(**record)
            self.pending.pop(answer.query_id, None)
            if answer.choice in FINAL_CHOICES:
                self.answered[answer.query_id] = answer
            else:
                self.skips += 1

    def _write(self, record: dict[str, Any]) -> None:
        self._log.append(record)
        self._apply(record)
