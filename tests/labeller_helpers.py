"""Labellers that fail on their first query, then answer: the oracle node must answer SKIPPED
with the reason and keep serving. Each is a factory, given to the node by import path
``labeller_helpers:<name>`` (this folder is on the tests' Python path)."""

from __future__ import annotations

import time
from typing import Any

from prefmpc_learner.labellers.protocol import LabellerContext


class FirstFails:
    """Answers ``first`` (by the option ``answer``, default 1.0) after its first call fails."""

    def __init__(self, failure: str, answer: float) -> None:
        self.failure, self.answer, self.calls = failure, answer, 0

    def compare(self, first: Any, second: Any) -> Any:
        self.calls += 1
        if self.calls > 1:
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
    return FirstFails(str(options.pop("failure")), float(options.pop("answer", 1.0)))
