"""Tests of the peers (GLISp and preference BO) as strategies of an ask/tell loop."""

import math

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.al_loop import ALLoop
from prefmpc_learner.loop.drive import BatchSimulator, drive
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import split_generators
from prefmpc_learner.peers.glisp import GLISp
from prefmpc_learner.peers.peer_loop import PeerStrategy
from prefmpc_learner.peers.prefbo import PreferenceBO
from prefmpc_learner.registries import STRATEGIES, is_peer
from prefmpc_plant.model import oscillating_masses

SMALL = ALConfig.flat(n_controllers=4, n_initial=6, n_pool=8, n_eval=3, iterations=2, horizon=8,
                      n_steps=10)  # fmt: skip
PEER_STRATEGIES = STRATEGIES.names(tagged="peer")


@pytest.fixture(scope="module")
def plant():
    return oscillating_masses()


def _run(plant, strategy, seed=0):
    """A peer's whole run on the problem of ``seed``; its loop and result."""
    config = ALConfig.flat(**{**SMALL.to_flat(), "seed": seed})
    problem, rngs = split_generators(config, plant, np.random.default_rng(seed))
    loop = make_loop(problem, strategy, config, rngs[strategy])
    oracle = PreferenceFunction(problem.C, config.sizes.eps)
    return problem, loop, drive(loop, BatchSimulator(plant, config.sizes.horizon), oracle)


def test_strategy_names_keep_the_old_ones_first():
    # a loop's random stream is its strategy's position: new names go at the end
    assert STRATEGIES.names() == ("random", "pool", "qs", "full", "glisp", "prefbo")
    assert PEER_STRATEGIES == ("glisp", "prefbo")
    assert ALConfig().sizes.strategies == ("random", "pool", "qs", "full")


def test_the_registry_tags_agree_with_the_strategy_classes():
    for name in STRATEGIES.names():
        cls = STRATEGIES.load(name)
        assert cls.name == name
        assert cls.peer == is_peer(name) == ("peer" in STRATEGIES.entry(name).tags)
        assert cls.in_graph == ("reference" not in STRATEGIES.entry(name).tags)


def test_make_loop_builds_each_strategy_s_loop(plant):
    problem, rngs = split_generators(SMALL, plant, np.random.default_rng(0))
    for s in STRATEGIES.names():
        loop = make_loop(problem, s, SMALL, rngs[s])
        assert isinstance(loop, ALLoop)
        assert isinstance(loop.selection, PeerStrategy) == (s in PEER_STRATEGIES)
        assert loop.strategy == s
    assert isinstance(make_loop(problem, "glisp", SMALL, rngs["glisp"]).selection, GLISp)
    assert isinstance(make_loop(problem, "prefbo", SMALL, rngs["prefbo"]).selection, PreferenceBO)


@pytest.mark.parametrize("strategy", PEER_STRATEGIES)
def test_a_peer_spends_the_budget_on_fresh_states_and_records_its_best(plant, strategy):
    problem, loop, res = _run(plant, strategy)
    budget = SMALL.sizes.label_budget
    assert budget == SMALL.sizes.n_initial + SMALL.sizes.iterations * SMALL.sizes.n_k == 8
    assert [h.n_labels for h in res.history] == list(range(1, budget + 1))
    assert [h.iteration for h in res.history] == list(range(1, budget + 1))
    assert [h.pair_ids for h in res.history] == [(k,) for k in range(budget)]
    lo, hi = SMALL.sizes.c0_log10_range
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
        assert h.eval_settling.shape == (SMALL.sizes.n_eval,)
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
    assert loop.selection.search.glisp.n_initial_random == SMALL.sizes.n_initial
    assert res.history[-1].fit["active"]  # the RBF surrogate chose the last samples


def test_prefbo_recommends_the_map_maximiser_of_the_points_run(plant):
    _, loop, res = _run(plant, "prefbo")
    search = loop.selection.search
    f = np.asarray(search.gp.f)[: len(search.unit)]
    assert res.final.controller_id == f"prefbo/p{int(np.argmax(f))}"
    assert res.pairs[0][0][0] == "prefbo/p0"
    assert res.pairs[0][1][0] == "prefbo/p1"
    assert len(search.comparisons) == SMALL.sizes.label_budget
    assert res.final.fit["newton_step"] < 1e-8
    assert res.final.loss == pytest.approx(-float(search.gp.loglik) / SMALL.sizes.label_budget)
