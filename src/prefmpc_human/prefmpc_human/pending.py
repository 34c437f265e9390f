"""The human node's durable record of queries and answers (JSON lines, fsync), without rclpy.

Every event is one line: a query that arrived (with both trajectories, so a restarted node can
show it again), an answer, or a withdrawal of an answer. Replaying the log gives the pending set,
the answered ones and the withdrawn ones, so a restart of the human node or of the learner loses
nothing and never asks an answered query again. A skip is logged too but answers nothing: the
query leaves the pending set, and the learner may ask it again. A withdrawal is stored once the
learner, which owns the labels, has taken it (`/prefmpc/withdraw`); the learner then asks the
same pair again under a new query id, so every query id has at most one answer.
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


class WithdrawRejectedError(ValueError):
    """A withdrawal that was not stored; the text is the reason given back to the person."""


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


@dataclass
class Withdrawal:
    """An answer taken back (the learner took it; its pair is asked again as `requery_id`)."""

    query_id: str
    requested_by: str = "human"
    comment: str = ""
    requery_id: str = ""
    withdrawn_at: float = field(default_factory=time.time)


class PendingStore:
    """Pending and answered queries, replayed from and appended to `path` (one JSON per line)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._log = DurableLog(self.path)
        self.pending: dict[str, Query] = {}
        self.answered: dict[str, Answer] = {}  # standing answers, in the order they were given
        self.withdrawn: dict[str, tuple[Answer, Withdrawal]] = {}  # taken back, with the answer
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
        if query_id in self.withdrawn:
            again = self.withdrawn[query_id][1].requery_id or "a new id"
            raise AnswerRejectedError(f"withdrawn: {query_id!r} is asked again as {again!r}")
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

    def check_withdraw(self, query_id: str) -> Answer:
        """The standing answer to `query_id`, or WithdrawRejectedError saying why it has none."""
        if query_id in self.withdrawn:
            again = self.withdrawn[query_id][1].requery_id
            raise WithdrawRejectedError(
                f"already withdrawn: {query_id!r}"
                + (f" (asked again as {again!r})" if again else "")
            )
        if query_id in self.pending:
            raise WithdrawRejectedError(f"not answered yet: {query_id!r} is pending")
        if query_id not in self.answered:
            raise WithdrawRejectedError(f"unknown query id {query_id!r}: no answer to withdraw")
        return self.answered[query_id]

    def withdraw(
        self, query_id: str, requested_by: str, comment: str = "", requery_id: str = ""
    ) -> Withdrawal:
        """Store a withdrawal durably (after the learner took it); WithdrawRejectedError if the
        answer is not standing or cannot be stored."""
        self.check_withdraw(query_id)
        if len(comment) > MAX_COMMENT:
            raise WithdrawRejectedError(f"comment over {MAX_COMMENT} characters ({len(comment)})")
        withdrawal = Withdrawal(query_id, requested_by, comment, requery_id)
        try:
            self._write({"event": "withdraw", **asdict(withdrawal)})
        except DurableLogError as exc:
            raise WithdrawRejectedError(f"not stored: {exc.strerror}") from exc
        return withdrawal

    def last_standing(self) -> str | None:
        """The query id of the most recent answer that stands (the one "undo" takes back)."""
        return next(reversed(self.answered), None)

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
        elif event == "withdraw":
            withdrawal = Withdrawal(**record)
            if withdrawal.query_id in self.answered:
                answer = self.answered.pop(withdrawal.query_id)
                self.withdrawn[withdrawal.query_id] = (answer, withdrawal)

    def _write(self, record: dict[str, Any]) -> None:
        self._log.append(record)
        self._apply(record)
