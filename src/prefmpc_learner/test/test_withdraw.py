"""Withdrawals in the ask/tell loop (`ALLoop.withdraw`): the label leaves the dataset, its pair
is asked again in the open round or the next, the refit uses the new answer, and when in the
gap between two rounds a withdrawal arrives does not change the run."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.al_loop import ALLoop, WithdrawalError
from prefmpc_learner.loop.drive import BatchSimulator
from prefmpc_learner.loop.problem import make_problem
from prefmpc_learner.loop.requests import LabelRequest, Withdrawal
from prefmpc_plant.model import oscillating_masses

CONFIG = ALConfig.flat(n_controllers=4, n_initial=6, n_pool=10, n_eval=3, iterations=3, horizon=8,
                  n_steps=10, search_rounds=2)  # fmt: skip
PLANT = oscillating_masses()
ORACLE = PreferenceFunction(PLANT.C, CONFIG.sizes.eps)
SIZES = CONFIG.sizes
Hook = Callable[[ALLoop, str, object], None]
LAST = "the run has had its last label round: nothing would be fitted again"


@pytest.fixture(scope="module")
def problem():
    return make_problem(CONFIG, PLANT, np.random.default_rng(0))


def drive(problem, strategy: str = "pool", hook: Hook | None = None, flip: set | None = None,
          first: dict | None = None):  # fmt: skip
    """One run of `strategy`, the oracle answering (a pair in `flip` gets the other answer
    when asked again; one in `first` that answer the first time); `hook(loop, event, item)`
    after each label told ("label", pair id) and each trajectory told ("trajectory", key).
    The loop keeps the pair ids of each label request in `requests`."""
    loop = ALLoop(problem, strategy, CONFIG, np.random.default_rng(1))
    simulator, cache, asked = BatchSimulator(PLANT, SIZES.horizon), {}, set()
    loop.requests = []  # type: ignore[attr-defined]
    while (request := loop.next_request()) is not None:
        if isinstance(request, LabelRequest):
            loop.requests.append([t.pair_id for t in request.tasks])  # type: ignore[attr-defined]
            for task in request.tasks:
                label = float(ORACLE(loop.trajectory(task.first), loop.trajectory(task.second)))
                if task.pair_id in asked and task.pair_id in (flip or set()):
                    label = 1.0 - label
                elif task.pair_id not in asked and task.pair_id in (first or {}):
                    label = first[task.pair_id]  # type: ignore[index]
                loop.tell_label(task.pair_id, label)
                asked.add(task.pair_id)
                if hook:
                    hook(loop, "label", task.pair_id)
            continue
        cache.update(simulator([t for t in request.tasks if t.key not in cache]))
        for task in request.tasks:
            loop.tell_trajectory(task.key, cache[task.key])
            if hook:
                hook(loop, "trajectory", task.key)
    return loop


def thetas(loop: ALLoop) -> list:
    return [(h.n_labels, h.pair_ids, h.theta.to_dict())
            for h in loop.history]  # fmt: skip


def test_in_an_open_round_the_pair_is_asked_again_in_it_and_the_refit_has_the_new_answer(
    problem,
):
    def hook(loop, event, item):
        if event == "label" and item == 3 and not loop.withdrawals:  # D^0 still open
            old = loop.labels[1]
            assert loop.withdraw(1) == 0
            assert 1 not in loop.labels
            assert loop.withdrawals == [Withdrawal(1, old, 0)]

    loop = drive(problem, hook=hook, flip={1})
    plain = drive(problem)
    assert loop.requests[0] == list(range(SIZES.n_initial))
    assert loop.requests[1] == [1]  # the same round, asked again after the rest
    assert loop.labels[1] == 1.0 - plain.labels[1]  # the new answer is the one fitted
    assert [h.n_labels for h in loop.history] == [h.n_labels for h in plain.history]
    # bit for bit the run of a person who had given the second answer the first time
    assert thetas(loop) == thetas(drive(problem, first={1: loop.labels[1]}))
    assert thetas(loop) != thetas(plain)


def test_between_rounds_it_takes_effect_as_the_next_round_opens_after_its_selection(problem):
    def hook(loop, event, item):
        # the evaluation episodes of theta^0: D^0 is labelled, round 1 not open yet
        gap = event == "trajectory" and loop.history == [] and len(loop.labels) == SIZES.n_initial
        if gap and not loop.withdrawals:
            assert loop.withdraw(0) == 1
            assert 0 in loop.labels  # kept until round 1 opens

    loop = drive(problem, hook=hook, flip={0})
    plain = drive(problem)
    # round 1 asked its own pick (selected with the label still there) and pair 0 again
    assert loop.history[1].pair_ids == plain.history[1].pair_ids
    assert loop.requests[1] == [*plain.history[1].pair_ids, 0]
    assert loop.history[1].n_labels == plain.history[1].n_labels
    assert loop.labels[0] == 1.0 - plain.labels[0]
    assert loop.withdrawals[0].round == 1
    assert thetas(loop)[0] == thetas(plain)[0]  # the history as it was made


def test_when_in_the_gap_between_rounds_it_arrives_changes_nothing(problem):
    """What makes a resumed run that replays withdrawals end as the uninterrupted one."""

    def at(point: int) -> Hook:
        count = {"trajectories": 0}

        def hook(loop, event, item):
            if len(loop.history) != 1 or loop.withdrawals:
                return
            if event == "trajectory":
                count["trajectories"] += 1
            if count["trajectories"] >= point:  # in iteration 1's gap, `point` episodes in
                loop.withdraw(2)

        return hook

    runs = [drive(problem, "qs", hook=at(point), flip={2}) for point in (1, 4, 10**9)]
    assert runs[0].withdrawals == runs[1].withdrawals
    assert runs[2].withdrawals == []  # (the gap has fewer episodes)
    assert thetas(runs[0]) == thetas(runs[1])
    assert thetas(runs[0]) != thetas(runs[2])


def test_a_withdrawal_that_cannot_be_is_refused_with_the_reason(problem):
    reasons = []

    def hook(loop, event, item):
        if event == "label" and item == 2 and not loop.withdrawals:
            reasons.append(loop.withdraw_refusal(5))  # D^0's last, not labelled yet
            loop.withdraw(2)
            with pytest.raises(WithdrawalError, match="pair 2 is withdrawn already"):
                loop.withdraw(2)
        if event == "label" and len(loop.history) == SIZES.iterations:  # the last label
            reasons.append(loop.withdraw_refusal(0))

    loop = drive(problem, hook=hook)
    assert reasons == ["pair 5 has no label", LAST]
    with pytest.raises(WithdrawalError, match="last label round"):
        loop.withdraw(0)


def test_predicting_an_answer_changes_nothing(problem):
    predictions = []

    def hook(loop, event, item):
        if event == "label":
            predictions.append(loop.preference_probability(item))

    loop = drive(problem, hook=hook)
    assert predictions[0] is None  # D^0: no fit yet
    later = [p for p in predictions[SIZES.n_initial :] if p is not None]
    assert len(later) == SIZES.iterations
    assert all(0.0 <= p <= 1.0 for p in later)
    assert thetas(loop) == thetas(drive(problem))
