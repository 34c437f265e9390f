"""Tests of prefmpc_learner.fit.policy_search: the batched DARE, the clipped-LQR model against the
exact MPC, and a search that never returns a theta the label model likes less than the fit or
the incumbent."""

import numpy as np
import pytest
import scipy.linalg

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.fit import policy_search
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.label_model import LabelModel
from prefmpc_learner.fit.policy_search import (
    ExactRuns,
    SearchSettings,
    _dare_batch,
    clipped_lqr_profiles,
    search_theta,
    utility,
)
from prefmpc_learner.trajectory import simulate_batch
from prefmpc_mpc.stability import check_theta, stabilizing_theta
from prefmpc_plant.model import plant_by_name

PLANT = plant_by_name("oscillating_masses")
N = 30
LAYOUT = ProfileLayout(N, PLANT.C.shape[0], PLANT.nu)


def _settings(**kw) -> SearchSettings:
    base = dict(rounds=3, population=8, radius=4.0, checked=2, preference=0.6, terminal="dare")
    return SearchSettings(**{**base, **kw})


def _model(strength: float = 1.0) -> LabelModel:
    """A label model that prefers small outputs, late ones most, and mildly small inputs;
    ``strength`` scales its weights (how sharply it prefers)."""
    w = np.concatenate([np.linspace(0.1, 1.0, N + 1), np.full(N, 0.05)])
    w = strength * w * (1.0 + 0.1 * np.random.default_rng(0).random(w.size))
    totals = LAYOUT.columns(("output", "input"))
    return LabelModel(w, np.ones(w.size), 1.0, np.eye(w.size), (0.0,), 0.0, totals)


def _theta(q: float = 1.0, r: float = 1.0):
    return stabilizing_theta(PLANT.A, PLANT.B, q * np.eye(6), r * np.eye(2), np.zeros((6, 6)))


def _x0s(n: int, scale: float = 1.0) -> np.ndarray:
    return scale * PLANT.sample_x0(np.random.default_rng(3), n)


def _profiles(theta, x0s: np.ndarray) -> np.ndarray:
    """The exact MPC's runs of ``theta`` from ``x0s``, as profiles."""
    runs = simulate_batch(PLANT, theta, x0s, N, horizon=N).trajectories
    return LAYOUT.of_trajectories(runs, PLANT.C)


def _runs(x0s: np.ndarray) -> ExactRuns:
    return ExactRuns(PLANT, x0s, LAYOUT, N)


def _search(*args, **kw):
    found = search_theta(*args, **kw)
    return found.theta, found.report


def test_batched_dare_is_scipys():
    rng = np.random.default_rng(0)
    Qs = np.stack([np.diag(10.0 ** rng.uniform(-2, 2, 6)) for _ in range(5)])
    Rs = np.stack([np.diag(10.0 ** rng.uniform(-2, 2, 2)) for _ in range(5)])
    P, ok = _dare_batch(PLANT.A, PLANT.B, Qs, Rs)
    assert ok.all()
    for k in range(5):
        ref = scipy.linalg.solve_discrete_are(PLANT.A, PLANT.B, Qs[k], Rs[k])
        np.testing.assert_allclose(P[k], ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())


def test_the_model_is_the_mpc_where_the_inputs_are_free():
    # small states: no input bound is active, the MPC with its DARE terminal cost is the LQR
    theta = _theta(q=3.0, r=0.5)
    x0s = _x0s(6, scale=0.05)
    exact = simulate_batch(PLANT, theta, x0s, N, horizon=N).trajectories
    assert max(np.abs(t.u).max() for t in exact) < float(PLANT.u_max[0])
    model, ok = clipped_lqr_profiles(PLANT, theta.Q[None], theta.R[None], x0s, LAYOUT)
    assert ok.all()
    np.testing.assert_allclose(model[0], LAYOUT.of_trajectories(exact, PLANT.C), atol=1e-6)


def test_the_model_tracks_the_mpc_where_inputs_saturate():
    theta = _theta(q=1.0, r=1e-3)
    x0s = _x0s(40)
    exact = utility(_model(), _profiles(theta, x0s))
    model, _ = clipped_lqr_profiles(PLANT, theta.Q[None], theta.R[None], x0s, LAYOUT)
    approx = utility(_model(), model[0])
    assert abs(approx.mean() - exact.mean()) < 0.05 * abs(exact.mean())


def test_search_improves_on_the_fit_and_is_a_function_of_its_inputs():
    theta, model, x0s = _theta(q=1.0, r=10.0), _model(), _x0s(24)
    got, report = _search(theta, model, _runs(x0s), _settings(), np.random.default_rng(5))
    again, _ = _search(theta, model, _runs(x0s), _settings(), np.random.default_rng(5))
    assert got == again
    assert report["search_gain"] > 0.0
    assert report["search_preference"] >= 0.6
    assert report["search_pick"] > 0
    assert report["search_max_log_scale"] <= 4.0
    exact = [utility(model, _profiles(th, x0s)).mean() for th in (got, theta)]
    assert exact[0] - exact[1] == pytest.approx(report["search_gain"], rel=1e-9)
    assert check_theta(PLANT, got, N).stable
    np.testing.assert_allclose(np.trace(got.Q) + np.trace(got.R), 8.0)  # normalized


def test_search_keeps_the_fit_when_nothing_is_checked_or_nothing_is_better():
    theta, model, x0s = _theta(), _model(), _x0s(12)
    kept, report = _search(theta, model, _runs(x0s), _settings(checked=0),
                                np.random.default_rng(0))  # fmt: skip
    assert kept is theta
    assert report["search_pick"] == 0
    # a label model that barely prefers anything: its best candidate is not preferred enough
    vague = _model(strength=1e-3)
    kept, report = _search(_theta(r=10.0), vague, _runs(x0s), _settings(),
                                np.random.default_rng(0))  # fmt: skip
    assert report["search_pick"] == 0
    assert report["search_gain"] == 0.0
    assert 0.5 < report["search_best_preference"] < 0.6
    # the same search under the sharper model moves: the threshold is what held it back
    _, report = _search(_theta(r=10.0), model, _runs(x0s), _settings(),
                             np.random.default_rng(0))  # fmt: skip
    assert report["search_pick"] > 0


def test_the_incumbent_stays_while_the_model_prefers_it():
    model, x0s = _model(), _x0s(12)
    slow, good = _theta(q=1.0, r=10.0), _theta(q=3.0, r=0.05)
    narrow = _settings(radius=0.05)  # the search cannot get far from the slow fit
    kept, report = _search(slow, model, _runs(x0s), narrow, np.random.default_rng(0),
                                incumbent=good)  # fmt: skip
    assert kept is good
    assert report["search_kept_incumbent"]
    assert report["search_pick"] == narrow.checked + 1
    assert report["search_gain"] > 0.0
    assert report["search_max_log_scale"] == 0.0
    # an incumbent the model likes less than the fit is dropped
    dropped, report = _search(good, model, _runs(x0s), narrow, np.random.default_rng(0),
                                   incumbent=slow)  # fmt: skip
    assert dropped is not slow
    assert not report["search_kept_incumbent"]


def test_config_policy_follows_the_label_model():
    assert ALConfig().search.policy == "search"
    assert ALConfig.flat(label_model="none").search.policy == "fit"
    assert ALConfig.flat(recipe="paper").search.policy == "fit"
    with pytest.raises(ValueError, match="a label model"):
        ALConfig.flat(label_model="none", policy="search")
    with pytest.raises(ValueError, match="search_population"):
        ALConfig.flat(search_population=1)


def test_kept_runs_change_nothing_and_save_the_fit_and_incumbent_runs(monkeypatch):
    model, x0s = _model(), _x0s(12)
    fit = _theta(q=1.0, r=10.0)
    calls = []
    simulate = policy_search.simulate_batch

    def counted(plant, th, *args, **kw):
        calls.append(th)
        return simulate(plant, th, *args, **kw)

    monkeypatch.setattr(policy_search, "simulate_batch", counted)
    chained, incumbent = _runs(x0s), None
    for k in range(3):  # "full": one fit, each search's pick the next one's incumbent
        rng = np.random.default_rng(k)
        got, report = _search(fit, model, chained, _settings(), rng, incumbent)
        again, report_again = _search(fit, model, _runs(x0s), _settings(),
                                           np.random.default_rng(k), incumbent)  # fmt: skip
        assert got == again
        assert report == report_again
        incumbent = got
    checked = _settings().checked
    # fresh: the fit, the checked and (after the first) the incumbent, each time
    fresh_runs = 3 * (1 + checked) + 2
    # chained: the fit once, the checked each time, the incumbent never (it was the last pick)
    chained_runs = 1 + 3 * checked
    assert len(calls) == fresh_runs + chained_runs
    assert sum(th is fit for th in calls) == 3 + 1


def test_the_decision_is_every_rival_against_the_pick():
    model, x0s = _model(), _x0s(12)
    fit, incumbent = _theta(q=1.0, r=10.0), _theta(q=3.0, r=0.05)
    settings = _settings()
    found = search_theta(fit, model, _runs(x0s), settings, np.random.default_rng(0), incumbent)
    assert len(found.rivals) == settings.checked + 1  # the fit, the checked, the incumbent
    assert all(th is not found.theta for th in found.rivals)
    assert any(th is fit for th in found.rivals) or found.theta is fit
    expected = np.concatenate(
        [_profiles(th, x0s) - _profiles(found.theta, x0s) for th in found.rivals]
    )
    np.testing.assert_allclose(found.decision, expected, atol=1e-9)
    # the decision's mean logit per rival is the pick's mean utility gain over it
    z = model.logit(found.decision).reshape(len(found.rivals), -1).mean(axis=1)
    picked = utility(model, _profiles(found.theta, x0s)).mean()
    gains = np.array([picked - utility(model, _profiles(th, x0s)).mean() for th in found.rivals])
    np.testing.assert_allclose(z, gains, rtol=1e-9, atol=1e-12)
