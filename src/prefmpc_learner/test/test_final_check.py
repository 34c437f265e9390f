"""The final check (`ALLoop.final_check`): the learned MPC against the C^0 member the answers
favour, judged by the answers themselves; the one the labeller prefers more often is published."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.al_loop import FINAL_CHECK, ALLoop, WithdrawalError
from prefmpc_learner.loop.drive import BatchSimulator
from prefmpc_learner.loop.problem import TrajKey, make_problem
from prefmpc_learner.loop.progress import favoured
from prefmpc_learner.loop.requests import LabelRequest, LabelTask
from prefmpc_plant.model import oscillating_masses

PLANT = oscillating_masses()
BASE = ALConfig.flat(n_controllers=4, n_initial=6, n_pool=10, n_eval=3, iterations=3,
                     horizon=8, n_steps=10, search_rounds=2)  # fmt: skip
CHECKED = BASE.replace(final_check=4)
ORACLE = PreferenceFunction(PLANT.C, BASE.sizes.eps)
Answer = Callable[[ALLoop, LabelTask], float]


def paper_answer(loop: ALLoop, task: LabelTask) -> float:
    return float(ORACLE(loop.trajectory(task.first), loop.trajectory(task.second)))


def prefers(side: Callable[[TrajKey], bool]) -> Answer:
    """The paper's answer, but in a pair where ``side`` picks one run that run wins."""

    def answer(loop: ALLoop, task: LabelTask) -> float:
        first, second = side(task.first), side(task.second)
        if first != second:
            return 1.0 if first else 0.0
        return paper_answer(loop, task)

    return answer


def learned(key: TrajKey) -> bool:
    return "/k" in key[0]


def c0(key: TrajKey) -> bool:
    return not learned(key)


@pytest.fixture(scope="module")
def problem():
    return make_problem(BASE, PLANT, np.random.default_rng(0))


def drive(problem, config: ALConfig, answer: Answer = paper_answer, strategy: str = "pool"):
    loop = ALLoop(problem, strategy, config, np.random.default_rng(1))
    simulator, rounds = BatchSimulator(PLANT, config.sizes.horizon), []
    while (request := loop.next_request()) is not None:
        if isinstance(request, LabelRequest):
            rounds.append([t.pair_id for t in request.tasks])
            for task in request.tasks:
                loop.tell_label(task.pair_id, answer(loop, task))
            continue
        for key, traj in simulator(list(request.tasks)).items():
            loop.tell_trajectory(key, traj)
    return loop, rounds


def test_without_a_final_check_the_run_asks_and_records_nothing_more(problem):
    loop, rounds = drive(problem, BASE)
    assert all(h.start != FINAL_CHECK for h in loop.history)
    assert len(loop.history) == 1 + BASE.sizes.iterations
    assert len(loop.labels) == BASE.sizes.label_budget == 6 + 3
    assert len(rounds) == 4


@pytest.mark.parametrize("strategy", ["random", "pool", "qs"])
def test_the_check_asks_its_pairs_last_and_keeps_the_learned_mpc_when_it_wins(problem, strategy):
    loop, rounds = drive(problem, CHECKED, prefers(learned), strategy)
    plain, _ = drive(problem, BASE, prefers(learned), strategy)
    *iterations, check = loop.history
    assert [h.theta for h in iterations] == [h.theta for h in plain.history]  # unchecked's
    assert check.start == FINAL_CHECK
    assert check.controller_id == iterations[-1].controller_id
    assert check.n_labels == len(loop.labels) == CHECKED.sizes.label_budget == 13
    tally = check.fit[FINAL_CHECK]
    assert tally == {"learned": iterations[-1].controller_id, "rival": tally["rival"],
                     "states": 4, "learned_wins": 4.0, "kept": "learned"}  # fmt: skip
    pairs = [loop.pairs[i] for i in rounds[-1]]
    assert len(pairs) == 4
    assert [learned(first) for first, _ in pairs] == [True, False, True, False]
    assert len({sid for (_, sid), _ in pairs}) == 4  # new states, one pair each
    assert all(sid.startswith(f"{loop.name}/f") for (_, sid), _ in pairs)


def test_a_learned_mpc_that_loses_the_check_gives_way_to_the_favoured_c0_member(problem):
    loop, _ = drive(problem, CHECKED, prefers(c0))
    check = loop.history[-1]
    before = {i: label for i, label in loop.labels.items() if i not in check.pair_ids}
    rival = favoured(loop.pairs, before, problem.controllers)
    assert check.controller_id == rival == check.fit[FINAL_CHECK]["rival"]
    assert check.fit[FINAL_CHECK]["kept"] == "rival"
    assert check.fit[FINAL_CHECK]["learned_wins"] == 0.0
    assert check.theta == problem.controllers[rival]
    assert check.eval_settling.shape == (BASE.sizes.n_eval,)


def test_a_tie_of_the_check_keeps_the_learned_mpc(problem):
    loop, _ = drive(problem, CHECKED, lambda loop, task: 0.5)
    assert loop.history[-1].fit[FINAL_CHECK]["kept"] == "learned"


def test_the_last_rounds_label_may_be_withdrawn_until_the_check_is_answered(problem):
    loop = ALLoop(problem, "pool", CHECKED, np.random.default_rng(1))
    simulator = BatchSimulator(PLANT, CHECKED.sizes.horizon)
    while (request := loop.next_request()) is not None:
        if isinstance(request, LabelRequest):
            check = any("/f" in task.first[1] for task in request.tasks)
            for task in request.tasks:
                loop.tell_label(task.pair_id, paper_answer(loop, task))
            if check:
                with pytest.raises(WithdrawalError, match="last label round"):
                    loop.withdraw(0)
            continue
        for key, traj in simulator(list(request.tasks)).items():
            loop.tell_trajectory(key, traj)
    assert loop.history[-1].start == FINAL_CHECK


def test_a_negative_final_check_is_refused():
    with pytest.raises(ValueError, match="final_check"):
        BASE.replace(final_check=-1)
