"""A labeller that fails on one query (the first by default), and answers the others: the
oracle node must answer SKIPPED with the reason and keep serving, a direct run must stop with
the answers it had. Given by import path ``labeller_helpers:first_fails`` (this folder is on the
tests' Python path)."""

from __future__ import annotations

import time
from typing import Any

from prefmpc_learner.labellers.protocol import LabellerContext


class FirstFails:
    """Answers ``answer`` (option, default 1.0) but at its call number ``at`` (option, default
    1), which fails by ``failure``: raise, hang, none, two, nan or text."""

    def __init__(self, failure: str, answer: float, at: int) -> None:
        self.failure, self.answer, self.at, self.calls = failure, answer, at, 0

    def compare(self, first: Any, second: Any) -> Any:
        self.calls += 1
        if self.calls != self.at:
            return self.answer
        if self.failure == "raise":
            raise RuntimeError("the user's code broke")
        if self.failure == "hang":
            time.sleep(2.0)
            return self.answer
        return {"none": None, "two": 2, "nan": float("nan"), "text": "first"}[self.failure]

    def describe(self) -> dict[str, Any]:
        return {"name": f"first-{self.failure}", "summary": "fails once", "band": None}


def first_fails(context: LabellerContext) -> FirstFails:
    options = dict(context.options)
    return FirstFails(
        str(options.pop("failure")), float(options.pop("answer", 1.0)), int(options.pop("at", 1))
    )
