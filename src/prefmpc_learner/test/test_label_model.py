"""Tests of prefmpc_learner.fit.label_model: a certified and order-free fit, lam and the view by
CV, expected error reduction against exact refits, the Laplace draws."""

import numpy as np
import pytest
from scipy.special import expit

from prefmpc_learner.fit.information import label_entropy
from prefmpc_learner.fit.label_model import GRAD_TOL, View, _newton, fit_label_model
from prefmpc_learner.fit.prefmpc_fit import cv_folds

LAMS = (0.5, 5.0, 50.0, 500.0)


def _problem(n: int, noise: float, seed: int = 0):
    """Profile differences and labels drawn from a logistic model on them."""
    truth = np.random.default_rng(99).normal(size=12) * 2.0
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(n, 12))
    p = expit(g @ truth)
    y = (rng.random(n) < p).astype(float)
    flip = rng.random(n) < noise
    y[flip] = 1.0 - y[flip]
    return g, y


def test_fit_is_certified_and_a_function_of_the_labels_alone():
    g, y = _problem(60, 0.1)
    model = fit_label_model(g, y, LAMS, cv_folds(60, 5))
    assert model.distance_bound <= GRAD_TOL / model.lam
    assert model.distance_bound <= 1e-9
    # the same labels in another order (other folds too) give the same lam and weights
    order = np.random.default_rng(1).permutation(60)
    other = fit_label_model(g[order], y[order], LAMS, cv_folds(60, 5)[order])
    assert other.lam == model.lam
    np.testing.assert_allclose(other.weights, model.weights, atol=1e-9)
    # and the model predicts the labels' generator better than chance on new pairs
    g_new, y_new = _problem(400, 0.0, seed=5)
    assert np.mean((model.logit(g_new) > 0) == (y_new > 0.5)) > 0.7


def test_cv_shrinks_more_when_the_labels_carry_less():
    g, clean = _problem(80, 0.0)
    _, noisy = _problem(80, 0.45)
    folds = cv_folds(80, 5)
    assert fit_label_model(g, noisy, LAMS, folds).lam > fit_label_model(g, clean, LAMS, folds).lam


@pytest.mark.parametrize("targeted", [False, True])
def test_expected_error_reduction_follows_the_exact_refits(targeted):
    g, y = _problem(50, 0.1, seed=3)
    gc, _ = _problem(10, 0.0, seed=4)
    gt = _problem(30, 0.0, seed=6)[0] if targeted else gc  # the comparisons to be sure of
    model = fit_label_model(g, y, (5.0,), cv_folds(50, 5))
    approx = model.expected_pool_entropy(gc, gt if targeted else None)
    X, Xc, Xt = g / model.scale, gc / model.scale, gt / model.scale
    p = expit(Xc @ model.weights)
    exact = np.zeros(len(gc))
    for label, weight in ((1.0, p), (0.0, 1.0 - p)):
        for c in range(len(gc)):
            w, _, _ = _newton(np.vstack([X, Xc[c]]), np.append(y, label), model.lam)
            exact[c] += weight[c] * label_entropy(Xt @ w).sum()
    np.testing.assert_allclose(approx, exact, rtol=2e-2)
    assert np.argmin(approx) == np.argmin(exact)


def test_targeted_error_reduction_asks_along_the_target():
    g, y = _problem(50, 0.1, seed=3)
    model = fit_label_model(g, y, (0.5,), cv_folds(50, 5))
    untargeted_prefers_along = []
    for axis in range(12):
        direction = np.eye(12)[axis]
        target = np.outer(np.linspace(0.2, 1.0, 8), direction)  # comparisons along one feature
        candidates = np.stack([np.roll(2.0 * direction, 4), 2.0 * direction])  # across, along
        score = model.expected_pool_entropy(candidates, target)
        assert score[1] < score[0]  # the candidate along the target lowers its entropy more
        own = model.expected_pool_entropy(candidates)
        untargeted_prefers_along.append(own[1] < own[0])
    assert not all(untargeted_prefers_along)  # the target, not the candidates, decided it


def test_laplace_draws_centre_on_the_fit_and_follow_the_generator():
    g, y = _problem(40, 0.1)
    model = fit_label_model(g, y, LAMS, cv_folds(40, 5))
    a = model.sample_logits(g[:5], 4000, np.random.default_rng(2))
    b = model.sample_logits(g[:5], 4000, np.random.default_rng(2))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (4000, 5)
    spread = a.std(axis=0)
    assert np.all(np.abs(a.mean(axis=0) - model.logit(g[:5])) < 5 * spread / np.sqrt(4000))


def test_ties_are_soft_labels():
    g, y = _problem(30, 0.0)
    y[:10] = 0.5
    model = fit_label_model(g, y, LAMS, cv_folds(30, 5))
    assert model.distance_bound <= 1e-9
    with pytest.raises(AssertionError):  # a tie is not a win: the fit differs from y = 1
        np.testing.assert_allclose(
            fit_label_model(g, np.where(y == 0.5, 1.0, y), LAMS, cv_folds(30, 5)).weights,
            model.weights,
        )


def test_newton_reaches_its_tolerance_where_armijo_cannot_see_the_decrease():
    """Near the optimum the predicted decrease falls below the loss's rounding (|grad| ~ 1e-8
    at a loss ~ 10): the full step must still be taken, on every problem of this batch."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(300):
        n = int(rng.integers(20, 41))
        g = rng.normal(size=(n, 61)) * rng.uniform(0.1, 1.0, size=61)
        y = (rng.random(n) < expit(g @ rng.normal(size=61))).astype(float)
        for lam in LAMS[:2]:
            worst = max(worst, _newton(g / np.abs(g).max(axis=0), y, lam)[2])
    assert worst <= GRAD_TOL


def test_monotone_model_is_the_constrained_optimum():
    """Output weights >= 0, the others free: the batched projected Newton reaches the optimum
    of the same problem solved by L-BFGS-B with bounds, within its certified distance."""
    from scipy.optimize import minimize

    g, y = _problem(60, 0.2, seed=7)
    g[:, :4] *= -1.0  # the generator's signs: some output weights want to be negative
    model = fit_label_model(g, y, LAMS, cv_folds(60, 5), monotone=6)
    assert model.weights[:6].min() >= 0.0
    assert model.weights[:4].min() == 0.0
    assert model.weights[6:].min() < 0.0  # the free weights keep their sign
    assert model.distance_bound <= 1e-7
    X = g / model.scale

    def loss(w):
        z = X @ w
        grad = X.T @ (expit(z) - y) + model.lam * w
        return np.sum(np.logaddexp(0.0, z) - y * z) + 0.5 * model.lam * w @ w, grad

    bounds = [(0.0, None)] * 6 + [(None, None)] * 6
    ref = minimize(loss, np.zeros(12), jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000}).x  # fmt: skip
    np.testing.assert_allclose(model.weights, ref, atol=1e-6)
    # order-free, as the unconstrained fit
    order = np.random.default_rng(1).permutation(60)
    other = fit_label_model(g[order], y[order], LAMS, cv_folds(60, 5)[order], monotone=6)
    assert other.lam == model.lam
    np.testing.assert_allclose(other.weights, model.weights, atol=1e-7)


def test_monotone_model_equals_the_free_one_where_the_free_one_is_monotone():
    g, y = _problem(200, 0.0, seed=2)
    g = g * np.sign(np.random.default_rng(99).normal(size=12) * 2.0)  # every truth weight > 0
    free = fit_label_model(g, y, (5.0,), cv_folds(200, 5))
    assert free.weights[:6].min() > 0.0
    mono = fit_label_model(g, y, (5.0,), cv_folds(200, 5), monotone=6)
    np.testing.assert_allclose(mono.weights, free.weights, atol=1e-7)


def test_the_view_the_answers_need_is_chosen_by_cv_and_the_simpler_one_otherwise():
    # answers that depend on columns 6-11 only: a view without them cannot explain them
    rng = np.random.default_rng(7)
    g = rng.normal(size=(80, 12))
    truth = np.zeros(12)
    truth[6:] = 3.0
    y = (rng.random(80) < expit(g @ truth)).astype(float)
    first = np.arange(6)
    views = (View("first", first, np.ones(6)), View("all", np.arange(12), np.ones(12)))
    model = fit_label_model(g, y, LAMS, cv_folds(80, 5), views=views)
    assert model.view == "all"
    assert len(model.view_cv_loglik) == 2
    assert model.view_cv_loglik[1] > model.view_cv_loglik[0]
    # answers the first six columns explain: the smaller view is as good and kept on ties
    truth = np.zeros(12)
    truth[:6] = 3.0
    y = (rng.random(80) < expit(g @ truth)).astype(float)
    model = fit_label_model(g, y, LAMS, cv_folds(80, 5), views=views[:1] + views[:1])
    assert model.view == "first"
    np.testing.assert_array_equal(model.columns, first)
    # the model reads its own columns of any profile difference
    np.testing.assert_allclose(model.logit(g), (g[:, first] / model.scale) @ model.weights)


def test_a_boost_weakens_the_prior_on_its_columns():
    g, y = _problem(40, 0.0)
    every = np.arange(12)
    plain = fit_label_model(g, y, (50.0,), cv_folds(40, 5), views=(View("a", every, np.ones(12)),))
    boosted = fit_label_model(
        g, y, (50.0,), cv_folds(40, 5), views=(View("b", every, np.full(12, 4.0)),)
    )
    # a boost b on every column is lam / b^2: the same fit as a 16x weaker ridge
    weak = fit_label_model(g, y, (50.0 / 16.0,), cv_folds(40, 5))
    np.testing.assert_allclose(boosted.logit(g), weak.logit(g), rtol=1e-6, atol=1e-9)
    assert np.abs(boosted.logit(g)).mean() > np.abs(plain.logit(g)).mean()
