"""Tests of prefmpc_learner.fit.surrogate (eq:quad_cost, eq:prob, eq:learn:prob)."""

import jax.numpy as jnp
import numpy as np
import pytest

from prefmpc_learner.fit.surrogate import (
    Layout,
    PreferenceSurrogate,
    capacity,
    compilation_cache_dir,
    features,
    objective,
    params_to_theta,
    params_to_weights,
    random_params,
    theta_to_params,
    theta_to_weights,
    trace_counts,
)
from prefmpc_learner.trajectory import Trajectory
from prefmpc_mpc.theta import Theta

NX, NU, N = 2, 1, 5


def _random_trajs(rng, n, nx=NX, nu=NU, steps=N):
    return [
        Trajectory(x=rng.normal(size=(steps + 1, nx)), u=rng.normal(size=(steps, nu)))
        for _ in range(n)
    ]


def _sigma_direct(traj, theta):
    x, u = traj.x, traj.u
    stage = sum(x[i] @ theta.Q @ x[i] + u[i] @ theta.R @ u[i] for i in range(traj.n_steps))
    return stage + x[-1] @ theta.P @ x[-1]


def _random_theta(rng, nx=NX, nu=NU):
    mats = []
    for n in (nx, nu, nx):
        M = rng.normal(size=(n, n))
        mats.append(M @ M.T + 0.1 * np.eye(n))
    return Theta(*mats)


def test_sigma_from_features_equals_direct_sum():
    rng = np.random.default_rng(0)
    trajs = _random_trajs(rng, 5, nx=3, nu=2)
    theta = _random_theta(rng, 3, 2)
    F = features(trajs)
    assert F.shape == (5, 2 * 9 + 4)
    np.testing.assert_allclose(
        F @ theta_to_weights(theta), [_sigma_direct(t, theta) for t in trajs]
    )
    np.testing.assert_allclose(features(trajs[0]), F[0])


@pytest.mark.parametrize("diagonal", [False, True])
def test_parameterization_round_trip(diagonal):
    layout = Layout(3, 2, diagonal)
    p = random_params(layout, np.random.default_rng(1))
    assert p.shape == (layout.n_params,)
    theta = params_to_theta(p, layout)
    for M in (theta.Q, theta.R, theta.P):
        assert np.all(np.linalg.eigvalsh(M) >= -1e-12)
    if diagonal:
        np.testing.assert_allclose(np.diag(theta.Q), p[:3] ** 2)
        assert np.count_nonzero(theta.Q - np.diag(np.diag(theta.Q))) == 0
    else:
        L = np.zeros((3, 3))
        L[np.tril_indices(3)] = p[:6]
        np.testing.assert_allclose(theta.Q, L @ L.T)
    np.testing.assert_allclose(params_to_weights(p, layout), theta_to_weights(theta))
    np.testing.assert_allclose(np.asarray(params_to_weights(jnp.asarray(p), layout)),
                               theta_to_weights(theta))  # fmt: skip
    back = params_to_theta(theta_to_params(theta, layout), layout)
    for name in "QRP":
        np.testing.assert_allclose(getattr(back, name), getattr(theta, name), atol=1e-12)


def _numpy_objective(p, G, y, reg, layout):
    z = G @ params_to_weights(p, layout)
    prob = 1.0 / (1.0 + np.exp(-z))  # P(T, S) = sigmoid(sigma(S) - sigma(T))
    ce = -(y * np.log(prob) + (1 - y) * np.log(1 - prob))
    return reg * p @ p + ce.mean()


@pytest.mark.parametrize("diagonal", [False, True])
def test_objective_matches_numpy_and_gradient_matches_finite_differences(diagonal):
    import jax

    rng = np.random.default_rng(2)
    layout = Layout(NX, NU, diagonal)
    trajs = _random_trajs(rng, 20)
    F = 0.3 * features(trajs)
    G = F[10:] - F[:10]
    y = np.array([1, 0, 1, 1, 0, 0.5, 1, 0, 0, 1], dtype=float)
    G_pad = np.vstack([G, rng.normal(size=(6, G.shape[1]))])  # padding rows must not count
    y_pad = np.concatenate([y, np.ones(6)])
    mask = np.concatenate([np.ones(10), np.zeros(6)])
    p = random_params(layout, rng)
    reg = 1e-2
    args = (jnp.asarray(G_pad), jnp.asarray(y_pad), jnp.asarray(mask), reg, layout)
    value = float(objective(jnp.asarray(p), *args))
    assert value == pytest.approx(_numpy_objective(p, G, y, reg, layout), rel=1e-12)
    grad = np.asarray(jax.grad(objective)(jnp.asarray(p), *args))
    h = 1e-6
    fd = np.array([
        (_numpy_objective(p + h * e, G, y, reg, layout)
         - _numpy_objective(p - h * e, G, y, reg, layout)) / (2 * h)
        for e in np.eye(p.size)
    ])  # fmt: skip
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8)


def test_soft_label_half_is_minimized_at_equal_sigma():
    layout = Layout(1, 1, True)
    G = jnp.asarray([[1.0, 0.0, 0.0]])  # z = q^2
    loss = lambda q: float(objective(jnp.asarray([q, 1.0, 1.0]), G, jnp.asarray([0.5]),  # noqa: E731
                                     jnp.ones(1), 0.0, layout))  # fmt: skip
    assert loss(0.0) == pytest.approx(np.log(2.0))
    assert loss(0.0) < loss(0.5) < loss(1.0)


def _separable(rng, n):
    theta = _random_theta(rng)
    T, S = _random_trajs(rng, n), _random_trajs(rng, n)
    fT, fS = 0.2 * features(T), 0.2 * features(S)
    w = theta_to_weights(theta)
    y = (fT @ w <= fS @ w).astype(float)
    return fT, fS, y


def test_training_recovers_a_known_ranking():
    rng = np.random.default_rng(3)
    fT, fS, y = _separable(rng, 400)
    model = PreferenceSurrogate().fit(fT[:300], fS[:300], y[:300], key=np.random.default_rng(0))
    assert model.loss_ < 0.3
    assert model.loss_ <= model.adam_loss_
    assert np.mean(model.predict(fT[:300], fS[:300]) == y[:300]) >= 0.97
    assert np.mean(model.predict(fT[300:], fS[300:]) == y[300:]) >= 0.9
    p = model.prob(fT, fS)
    np.testing.assert_allclose(p, 1 / (1 + np.exp(model.sigma(fT) - model.sigma(fS))))
    assert isinstance(model.theta_, Theta)
    model.theta_.validate(NX, NU)


def test_fit_is_deterministic_and_warm_start_accepts_theta():
    rng = np.random.default_rng(4)
    fT, fS, y = _separable(rng, 30)
    a = PreferenceSurrogate(adam_steps=100).fit(fT, fS, y, key=np.random.default_rng(5))
    b = PreferenceSurrogate(adam_steps=100).fit(fT, fS, y, key=np.random.default_rng(5))
    np.testing.assert_array_equal(a.params_, b.params_)
    assert a.loss_ == b.loss_
    warm = PreferenceSurrogate(adam_steps=0, lbfgs_maxiter=0).fit(fT, fS, y, init=a.theta_)
    assert warm.loss_ == pytest.approx(a.loss_, rel=1e-6)  # jitter only
    with pytest.raises(ValueError, match="key"):
        PreferenceSurrogate().fit(fT, fS, y)


def test_jax_key_initialization():
    import jax

    layout = Layout(NX, NU)
    p1 = random_params(layout, jax.random.key(0))
    p2 = random_params(layout, jax.random.key(0))
    np.testing.assert_array_equal(p1, p2)
    assert p1.shape == (layout.n_params,)


def test_no_recompilation_within_a_capacity_bucket():
    assert [capacity(n) for n in (1, 20, 64, 65, 300)] == [64, 64, 64, 128, 512]
    rng = np.random.default_rng(6)
    fT, fS, y = _separable(rng, 130)
    model = PreferenceSurrogate(adam_steps=20, lbfgs_maxiter=5)
    model.fit(fT[:20], fS[:20], y[:20], key=0)
    before = trace_counts()
    for n in (21, 33, 64):
        model.fit(fT[:n], fS[:n], y[:n], key=0)
    assert trace_counts() == before
    model.fit(fT[:100], fS[:100], y[:100], key=0)  # next bucket: compiled once more
    after = trace_counts()
    assert after["adam"] == before["adam"] + 1
    model.fit(fT[:120], fS[:120], y[:120], key=0)
    assert trace_counts() == after


def test_compilation_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "explicit"))
    assert compilation_cache_dir() == str(tmp_path / "explicit")
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compilation_cache_dir() == str(tmp_path / "prefmpc" / "jax")
