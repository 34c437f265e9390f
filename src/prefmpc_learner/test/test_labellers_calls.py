"""A labeller that raises, returns no label or hangs: a clear error naming it and the query."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from prefmpc_learner.labellers.calls import MAX_HUNG, GuardedLabeller, LabellerError, as_label
from prefmpc_learner.trajectory import Trajectory

RUN = Trajectory(x=np.zeros((3, 1)), u=np.zeros((2, 1)))


class Answers:
    """A labeller that answers ``value`` (or calls it)."""

    def __init__(self, value) -> None:
        self.value = value

    def compare(self, first, second):
        return self.value() if callable(self.value) else self.value

    def describe(self):
        return {"name": "answers", "summary": "test", "band": None}


def fail():
    raise KeyError("no such run")


@pytest.mark.parametrize("value", [1, 0, 0.5, True, np.float64(1.0), np.int64(0)])
def test_labels_in_any_numeric_type_are_taken(value):
    assert GuardedLabeller(Answers(value)).ask(RUN, RUN) == float(value)


@pytest.mark.parametrize("value", [None, 2, float("nan"), "1", 0.3, [1.0], np.array([1.0])])
def test_a_value_that_is_no_label_is_an_error_naming_labeller_and_query(value):
    with pytest.raises(LabellerError) as caught:
        GuardedLabeller(Answers(value)).ask(RUN, RUN, "pair 7 of prefmpc/random")
    message = str(caught.value)
    assert message.startswith("labeller 'answers' on pair 7 of prefmpc/random: returned ")
    assert "not a label" in message
    assert as_label(value) is None


def test_a_labeller_that_raises_is_an_error_with_its_exception():
    with pytest.raises(LabellerError, match=r"'answers' on q3: raised KeyError: 'no such run'"):
        GuardedLabeller(Answers(fail)).ask(RUN, RUN, "q3")


def test_a_labeller_that_hangs_is_an_error_within_the_limit_and_is_not_asked_forever():
    release = threading.Event()
    guarded = GuardedLabeller(Answers(lambda: release.wait(30)), name="slow", timeout=0.2)
    start = time.monotonic()
    with pytest.raises(LabellerError, match=r"'slow' on q1: no answer within 0.2 s"):
        guarded.ask(RUN, RUN, "q1")
    assert time.monotonic() - start < 5.0
    for k in range(2, MAX_HUNG + 1):
        with pytest.raises(LabellerError, match="no answer"):
            guarded.ask(RUN, RUN, f"q{k}")
    with pytest.raises(LabellerError, match=f"not asked: it hung {MAX_HUNG} times"):
        guarded.ask(RUN, RUN, "q9")
    release.set()


def test_without_a_limit_the_call_runs_in_the_callers_thread():
    seen = []
    guarded = GuardedLabeller(
        Answers(lambda: seen.append(threading.get_ident()) or 1.0), timeout=None
    )
    assert guarded.ask(RUN, RUN) == 1.0
    assert seen == [threading.get_ident()]


def test_a_describe_that_raises_still_gives_a_name():
    class Nameless(Answers):
        def describe(self):
            raise RuntimeError

    with pytest.raises(LabellerError, match="labeller 'Nameless'"):
        GuardedLabeller(Nameless(None)).ask(RUN, RUN)
