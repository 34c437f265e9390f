"""Tests of prefmpc_learner.peer_loops (GLISp and preference BO as ask/tell loops)."""

import math

import numpy as np
import pytest

from prefmpc_learner.al_loop import ALLoop
from prefmpc_learner.direct import BatchSimulator, drive
from prefmpc_learner.peer_loops import SEARCHES, PeerLoop, label_budget, make_loop
from prefmpc_learner.preference import PreferenceFunction
from prefmpc_learner.problem import ALConfig, split_generators
from prefmpc_learner.strategies import AL_STRATEGIES, PEER_STRATEGIES, STRATEGIES
from prefmpc_plant.model import oscillating_masses

SMALL = ALConfig(n_controllers=4, n_initial=6, n_pool=8, n_eval=3, iterations=2, horizon=8,
                 n_steps=10)  # fmt: skip


@pytest.fixture(scope="module")
def plant():
    return oscillating_masses()


def _run(plant, strategy, seed=0):
    """A peer's whole run on the problem of ``seed``; its loop and result."""
    config = ALConfig(**{**SMALL.__dict__, "seed": seed})
    problem, rngs = split_generators(config, plant, np.random.default_rng(seed))
    loop = make_loop(problem, strategy, config, rngs[strategy])
    oracle = PreferenceFunction(problem.C, config.eps)
    return problem, loop, drive(loop, BatchSimulator(plant, config.horizon), oracle)


def test_strategy_names_keep_the_old_ones_first():
    assert STRATEGIES[: len(AL_STRATEGIES)] == ("random", "pool", "qs", "full")
    assert STRATEGIES == AL_STRATEGIES + PEER_STRATEGIES
    assert tuple(SEARCHES) == PEER_STRATEGIES
    assert ALConfig().strategies == AL_STRATEGIES


def test_make_loop_builds_each_strategy_s_loop(plant):
    problem, rngs = split_generators(SMALL, plant, np.random.default_rng(0))
    for s in STRATEGIES:
        loop = make_loop(problem, s, SMALL, rngs[s])
        assert isinstance(loop, PeerLoop) == (s in PEER_STRATEGIES)
        assert isinstance(loop, ALLoop)
    with pytest.raises(ValueError, match="peer strategy"):
        PeerLoop(problem, "pool", SMALL, rngs["pool"])


@pytest.mark.parametrize("strategy", PEER_STRATEGIES)
def test_a_peer_spends_the_budget_on_fresh_states_and_records_its_best(plant, strategy):
    problem, loop, res = _run(plant, strategy)
    budget = label_budget(SMALL)
    assert budget == SMALL.n_initial + SMALL.iterations * SMALL.n_k == 8
    assert [h.n_labels for h in res.history] == list(range(1, budget + 1))
    assert [h.iteration for h in res.history] == list(range(1, budget + 1))
    assert [h.pair_ids for h in res.history] == [(k,) for k in range(budget)]
    lo, hi = SMALL.c0_log10_range
    for k, ((ca, sa), (cb, sb)) in enumerate(res.pairs, start=1):
        assert sa == sb == f"{strategy}/x{k}"  # both from one new initial state
        x0 = loop.states[sa]
        assert np.all((problem.x0_min <= x0) & (x0 <= problem.x0_max))
        assert ca != cb
        assert ca.startswith(f"{strategy}/p")
        assert cb.startswith(f"{strategy}/p")
    for cid, theta in res.controllers.items():
        if cid.startswith(f"{strategy}/"):
            w = np.log10(np.concatenate([np.diag(theta.Q), np.diag(theta.R), np.diag(theta.P)]))
            assert np.all((lo <= w) & (w <= hi))
            assert np.count_nonzero(theta.Q - np.diag(np.diag(theta.Q))) == 0
    for h in res.history:
        assert res.controllers[h.controller_id] is h.theta
        assert h.eval_settling.shape == (SMALL.n_eval,)
        assert h.stability["spectral_radius"] >= 0.0
        assert h.fit["recipe"] == strategy
        assert math.isnan(h.loss) == (strategy == "glisp")


@pytest.mark.parametrize("strategy", PEER_STRATEGIES)
def test_a_peer_is_deterministic_and_leaves_numpy_s_global_generator_alone(plant, strategy):
    np.random.seed(123)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    runs = [_run(plant, strategy)[2] for _ in range(2)]
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    a, b = (
        [
            (h.controller_id, h.pair_ids, h.theta.to_dict(), h.eval_settling.tolist())
            for h in r.history
        ]
        for r in runs
    )
    assert a == b
    assert runs[0].pairs == runs[1].pairs
    assert runs[0].labels == runs[1].labels
    other = _run(plant, strategy, seed=1)[2]
    assert other.final.theta.to_dict() != runs[0].final.theta.to_dict()


def test_glisp_keeps_its_best_until_a_new_sample_wins(plant):
    _, loop, res = _run(plant, "glisp")
    best = res.pairs[0][1][0]  # the first query compares sample 1 with the best, sample 0
    assert (res.pairs[0][0][0], best) == ("glisp/p1", "glisp/p0")
    for k, h in enumerate(res.history):
        first, second = res.pairs[k][0][0], res.pairs[k][1][0]
        assert second == best  # every query: GLISp's next sample vs its current best
        best = first if res.labels[k] == 1.0 else best
        assert h.controller_id == best
    assert loop.search.glisp.n_initial_random == SMALL.n_initial
    assert res.history[-1].fit["active"]  # the RBF surrogate chose the last samples


def test_prefbo_recommends_the_map_maximiser_of_the_points_run(plant):
    _, loop, res = _run(plant, "prefbo")
    search = loop.search
    f = np.asarray(search.gp.f)[: len(search.unit)]
    assert res.final.controller_id == f"prefbo/p{int(np.argmax(f))}"
    assert res.pairs[0][0][0] == "prefbo/p0"
    assert res.pairs[0][1][0] == "prefbo/p1"
    assert len(search.comparisons) == label_budget(SMALL)
    assert res.final.fit["newton_step"] < 1e-8
    assert res.final.loss == pytest.approx(-float(search.gp.loglik) / label_budget(SMALL))
