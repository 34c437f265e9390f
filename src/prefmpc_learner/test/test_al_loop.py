"""Tests of prefmpc_learner.loop.al_loop (the ask/tell loop) and prefmpc_learner.loop.drive."""

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.al_loop import ALLoop
from prefmpc_learner.loop.drive import BatchSimulator, StepSimulator, drive, run_direct
from prefmpc_learner.loop.problem import make_problem
from prefmpc_learner.loop.requests import LabelRequest, SimTask, SimulateRequest
from prefmpc_mpc import batch as batch_module
from prefmpc_mpc.mpc import MPC
from prefmpc_plant.model import oscillating_masses

SMALL = ALConfig.flat(
    n_controllers=4,
    n_initial=6,
    n_pool=8,
    n_eval=3,
    iterations=2,
    horizon=8,
    n_steps=10,
    adam_steps=50,
    lbfgs_maxiter=50,
    recipe="paper",
)


@pytest.fixture(scope="module")
def plant():
    return oscillating_masses()


def _summary(results):
    out = {}
    for name, res in results.items():
        out[name] = [
            (h.iteration, h.n_labels, h.loss, h.pair_ids, h.eval_settling.tolist(),
             h.eval_max_u.tolist(), h.theta.to_dict(), h.start)
            for h in res.history
        ]  # fmt: skip
    return out


def test_run_direct_is_reproducible_and_complete(plant):
    a = run_direct(SMALL, plant)
    b = run_direct(SMALL, plant, np.random.default_rng(SMALL.sizes.seed))
    assert _summary(a) == _summary(b)
    assert set(a) == {"random", "pool", "qs", "full"}
    for name in ("random", "pool", "qs"):
        hist = a[name].history
        assert [h.iteration for h in hist] == [0, 1, 2]
        assert [h.n_labels for h in hist] == [6, 7, 8]
        assert all(h.eval_settling.shape == (3,) for h in hist)
        assert all(h.start in ("random", "warm") for h in hist)
    assert [h.n_labels for h in a["full"].history] == [14]
    assert a["full"].final.start in ("random", "warm")  # full gets the same two fits
    # pool and random pick distinct pool pairs (ids 6.. are the pool)
    for name in ("random", "pool"):
        picked = [i for h in a[name].history[1:] for i in h.pair_ids]
        assert len(set(picked)) == 2
        assert min(picked) >= 6
    # query synthesis grows the controller pool with the kept thetas
    qs = a["qs"]
    assert {h.controller_id for h in qs.history[1:]} <= set(qs.controllers)
    assert len(qs.pairs) == 8
    c = run_direct(SMALL.replace(seed=1), plant)
    assert _summary(c) != _summary(a)


def test_ask_tell_protocol(plant):
    problem = make_problem(SMALL, plant, np.random.default_rng(0))
    loop = ALLoop(problem, "pool", SMALL, np.random.default_rng(1))
    req = loop.next_request()
    assert isinstance(req, SimulateRequest)
    assert len(req.tasks) == 2 * (SMALL.sizes.n_initial + SMALL.sizes.n_pool)
    assert {t.key[1] for t in req.tasks} == {f"x{i}" for i in range(14)}
    with pytest.raises(KeyError):
        loop.tell_label(0, 1.0)
    # answering part of a request leaves exactly the rest outstanding
    from prefmpc_learner.trajectory import simulate

    mpc = MPC(plant, problem.controllers["c0"], horizon=SMALL.sizes.horizon)
    first = req.tasks[0]
    mpc.set_theta(first.theta)
    loop.tell_trajectory(first.key, simulate(plant, mpc, first.x0, first.n_steps))
    assert len(loop.next_request().tasks) == len(req.tasks) - 1
    with pytest.raises(KeyError):
        loop.tell_trajectory(first.key, simulate(plant, mpc, first.x0, first.n_steps))
    for task in loop.next_request().tasks:
        mpc.set_theta(task.theta)
        loop.tell_trajectory(task.key, simulate(plant, mpc, task.x0, task.n_steps))
    req = loop.next_request()
    assert isinstance(req, LabelRequest)
    assert [t.pair_id for t in req.tasks] == list(range(SMALL.sizes.n_initial))
    with pytest.raises(ValueError, match="label"):
        loop.tell_label(0, 2.0)
    for task in req.tasks:
        loop.tell_label(task.pair_id, 0.5)  # ties (soft labels) are accepted
    req = loop.next_request()  # theta^0 trained: evaluation episodes
    assert isinstance(req, SimulateRequest)
    assert {t.key for t in req.tasks} == {("pool/k0/random", e) for e in problem.eval_states}
    assert all(t.iteration == 0 for t in req.tasks)
    res = drive(loop, StepSimulator(plant, mpc), PreferenceFunction(plant.C))
    assert loop.done
    assert loop.next_request() is None
    assert len(res.history) == SMALL.sizes.iterations + 1


PREFMPC = ALConfig.flat(
    **{**SMALL.to_flat(), "recipe": "prefmpc", "acquisition": "auto", "qs_x0": "auto",
       "label_model": "auto", "policy": "auto", "rho_grid": (1e-3, 1e-1), "ensemble": 4,
       "qs_x0_candidates": 3, "search_rounds": 2, "search_population": 6, "search_states": 8}
)  # fmt: skip


@pytest.mark.parametrize("rule", ["scaled", "cv"])
def test_prefmpc_recipe_is_certified_stable_and_label_only(plant, rule):
    config = ALConfig.flat(**{**PREFMPC.to_flat(), "rho_rule": rule})
    a = run_direct(config, plant)
    for name, res in a.items():
        for h in res.history:
            assert h.start == "fit"
            assert h.fit["recipe"] == "prefmpc"
            assert h.fit["rho_rule"] == rule
            assert h.fit["worst_rel_gap"] <= 1e-6
            assert h.fit["bagged"]  # one fit (scaled) or the grid (cv), and the ensemble
            assert (h.fit["n_fits"] == 1 + config.fit.ensemble) == (rule == "scaled")
            assert (h.fit["rho"] in PREFMPC.fit.rho_grid) == (rule == "cv")
            assert h.stability["stable"], (name, h.iteration, h.stability)
            assert h.stability["spectral_radius"] < 1.0
            # the cost is distilled from the label model on every simulated pair: the pool's
            # (QS: the pool's and its own)
            assert h.fit["label_model_distance_bound"] <= 1e-9
            assert h.fit["label_model_lam"] in config.fit.label_lams
            own = h.iteration if name == "qs" else 0
            assert h.fit["n_rows"] == config.sizes.n_initial + config.sizes.n_pool + own
            # the policy search's theta, never below the fit's at its confidence
            assert h.fit["search_gain"] >= 0.0
            assert h.fit["search_candidates"] == 1 + 2 * 6
    # label-only: other evaluation states change what is reported, never what is learned
    other = ALConfig.flat(**{**config.to_flat(), "n_eval": 5})
    b = run_direct(other, plant)
    for name in a:
        assert [h.theta for h in a[name].history] == [h.theta for h in b[name].history]
        assert [h.pair_ids for h in a[name].history] == [h.pair_ids for h in b[name].history]


def test_the_policy_changes_the_theta_not_the_random_picks(plant):
    cfg = ALConfig.flat(**{**PREFMPC.to_flat(), "strategies": ("random", "full")})
    fit = run_direct(ALConfig.flat(**{**cfg.to_flat(), "policy": "fit"}), plant)
    search = run_direct(cfg, plant)
    assert [h.pair_ids for h in fit["random"].history] == [
        h.pair_ids for h in search["random"].history
    ]
    assert all("search_gain" not in h.fit for h in fit["random"].history)
    moved = [h.fit["search_pick"] > 0 for res in search.values() for h in res.history]
    for res in search.values():  # the thetas differ exactly where the search moved
        other = fit[res.name].history
        for h, f in zip(res.history, other, strict=True):
            assert (h.theta != f.theta) == (h.fit["search_pick"] > 0)
    assert any(moved)


def test_prefmpc_bald_and_uncertain_synthesis(plant):
    options = {"acquisition": "bald", "qs_x0": "uncertain", "ensemble": 4, "qs_x0_candidates": 3}
    cfg = ALConfig.flat(**{**PREFMPC.to_flat(), **options, "strategies": ("pool", "qs")})
    a = run_direct(cfg, plant)
    assert len(a["pool"].history) == cfg.sizes.iterations + 1
    qs = a["qs"]
    states = {qs.pairs[i][0][1] for h in qs.history[1:] for i in h.pair_ids}
    assert all(s.startswith("qs/x") and "c" in s.split("/x")[1] for s in states)
    b = run_direct(cfg, plant)
    assert [h.theta for h in a["qs"].history] == [h.theta for h in b["qs"].history]


def test_decision_scores_ask_about_the_search_and_duel_its_rivals(plant):
    options = {"acquisition": "decision", "qs_x0": "decision", "qs_x0_candidates": 3}
    cfg = ALConfig.flat(**{**PREFMPC.to_flat(), **options, "strategies": ("pool", "qs")})
    a = run_direct(cfg, plant)
    assert len(a["pool"].history) == cfg.sizes.iterations + 1
    problem = make_problem(cfg, plant, np.random.default_rng(0))
    runs: dict = {}
    qs = drive(ALLoop(problem, "qs", cfg, np.random.default_rng(1)),
               BatchSimulator(plant, cfg.sizes.horizon), PreferenceFunction(plant.C),
               runs)  # fmt: skip
    # every candidate state ran the search's rivals of the published MPC: the fit and the
    # checked candidates, but the pick (and the incumbent from the second search on)
    for h in qs.history[:-1]:
        k = h.iteration + 1
        rivals = {c for c, s in runs if c.startswith(f"{h.controller_id}/rival")
                  and s.startswith(f"qs/x{k}c")}  # fmt: skip
        assert len(rivals) == cfg.search.search_checked + (k > 1)
    asked = [qs.pairs[i] for h in qs.history[1:] for i in h.pair_ids]
    # each duel is the published MPC against an opponent from the same candidate state
    for (opponent, state), (mpc, same) in asked:
        assert state == same
        assert state.startswith("qs/x")
        assert mpc.startswith("qs/k")
        assert opponent != mpc
    # the rivals are queried, never kept as controllers of C^k
    assert not any("/rival" in c for c in qs.controllers)
    b = run_direct(cfg, plant)
    assert [h.theta for h in a["qs"].history] == [h.theta for h in b["qs"].history]
    assert [h.pair_ids for h in a["pool"].history] == [h.pair_ids for h in b["pool"].history]
    for option in ({"acquisition": "decision"}, {"qs_x0": "decision"}):
        with pytest.raises(ValueError, match="policy='search'"):
            ALConfig.flat(**option, policy="fit")


def test_no_answers_after_d0_still_runs_every_search(plant):
    cfg = ALConfig.flat(**{**PREFMPC.to_flat(), "n_k": 0, "strategies": ("random",)})
    res = run_direct(cfg, plant)["random"]
    assert [h.n_labels for h in res.history] == [cfg.sizes.n_initial] * (cfg.sizes.iterations + 1)
    assert all(h.pair_ids == () for h in res.history[1:])
    assert all("search_gain" in h.fit for h in res.history)


def test_without_a_label_model_the_cost_is_fitted_to_the_labels(plant):
    cfg = ALConfig.flat(**{**PREFMPC.to_flat(), "label_model": "none", "policy": "auto",
                     "strategies": ("pool", "qs")})  # fmt: skip
    a = run_direct(cfg, plant)
    for res in a.values():
        for h in res.history:
            assert h.fit["n_rows"] == h.n_labels
            assert "label_model_lam" not in h.fit
    assert len(a["qs"].pairs) == cfg.sizes.n_initial + cfg.sizes.iterations  # QS without the pool


def test_prefmpc_defaults_and_the_options_each_fit_supports():
    defaults = (
        PREFMPC.fit.label_model,
        PREFMPC.query.acquisition,
        PREFMPC.query.qs_x0,
        PREFMPC.search.policy,
    )
    assert defaults == ("monotone", "eer", "uncertain", "search")
    assert ALConfig.flat(penalty="trace").query.acquisition == "eer"  # the label model's eer
    # without a label model eer is the cost fit's, which needs the ridge fit
    assert ALConfig.flat(penalty="trace", label_model="none").query.acquisition == "margin"
    with pytest.raises(ValueError, match="ridge"):
        ALConfig.flat(penalty="trace", label_model="none", acquisition="eer")


def test_paper_recipe_rejects_posterior_options():
    for options in ({"acquisition": "bald"}, {"acquisition": "eer"}, {"qs_x0": "uncertain"},
                    {"label_model": "profile"}, {"label_model": "monotone"}):  # fmt: skip
        with pytest.raises(ValueError, match="prefmpc's fit"):
            ALConfig.flat(recipe="paper", **options)
    with pytest.raises(ValueError, match="recipe"):
        ALConfig.flat(recipe="nope")


def test_the_batch_simulator_keeps_each_controllers_active_sets_without_changing_a_run(
    plant, monkeypatch
):
    problem = make_problem(PREFMPC, plant, np.random.default_rng(0))
    (cid, theta), rng = next(iter(problem.controllers.items())), np.random.default_rng(1)
    kept = BatchSimulator(plant, PREFMPC.sizes.horizon)

    def tasks(n):
        return [SimTask((cid, f"s{j}"), theta, x0, -1, PREFMPC.sizes.n_steps)
                for j, x0 in enumerate(plant.sample_x0(rng, n))]  # fmt: skip

    built = []

    class Counted(batch_module.BatchMPC):
        def __init__(self, *args, **kwargs):
            built.append(self)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(batch_module, "BatchMPC", Counted)
    for batch in (tasks(6), tasks(9)):  # the second call starts from the first one's sets
        fresh = BatchSimulator(plant, PREFMPC.sizes.horizon)(batch)
        again = kept(batch)
        for key, traj in fresh.items():
            np.testing.assert_array_equal(again[key].x, traj.x)
            np.testing.assert_array_equal(again[key].u, traj.u)
    assert len(built) == 3  # two fresh simulators, and one BatchMPC kept for both calls
