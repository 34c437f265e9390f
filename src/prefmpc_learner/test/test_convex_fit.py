"""Tests of prefmpc_learner.fit.convex_fit: the certified convex solution of eq:learn:prob."""

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg

from prefmpc_learner.fit import convex_fit
from prefmpc_learner.fit.convex_fit import Model, fit, fit_many, fit_rows, log_likelihood
from prefmpc_learner.fit.surrogate import PreferenceSurrogate, features
from prefmpc_learner.trajectory import Trajectory, simulate
from prefmpc_mpc.theta import Theta
from prefmpc_plant.model import plant_by_name

NX, NU = 6, 2
TRUE_Q = np.diag([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
TRUE_W = np.concatenate([TRUE_Q.ravel(), 0.1 * np.eye(NU).ravel(), TRUE_Q.ravel()])


def _plant_pairs(n: int, seed: int, scale: float = 100.0, noise: float | None = 1.0):
    """Pairs of closed loops of the default plant (8 saturated LQR gains, shared x0).

    Labels from the ground-truth cost scale * sigma_true: Bradley-Terry draws with temperature
    ``noise`` (real-looking, noisy), or the exact preference if ``noise`` is None (separable).
    """
    rng = np.random.default_rng(seed)
    plant = plant_by_name()
    gains = []
    for _ in range(8):
        q, r = np.exp(rng.normal(size=NX)), np.exp(rng.normal(size=NU))
        P = scipy.linalg.solve_discrete_are(plant.A, plant.B, np.diag(q), np.diag(r))
        gains.append(np.linalg.solve(np.diag(r) + plant.B.T @ P @ plant.B, plant.B.T @ P @ plant.A))

    def law(K):
        return lambda x: np.clip(-K @ x, plant.u_min, plant.u_max)

    first, second = [], []
    for x0 in plant.sample_x0(rng, n):
        i, j = rng.choice(len(gains), 2, replace=False)
        first.append(simulate(plant, law(gains[i]), x0, 30))
        second.append(simulate(plant, law(gains[j]), x0, 30))
    fT, fS = features(first), features(second)
    z = scale * (fS - fT) @ TRUE_W
    if noise is None:
        y = (z > 0).astype(float)
    else:
        y = (rng.random(n) < 0.5 * (1.0 + np.tanh(0.5 * z / noise))).astype(float)
    return fT, fS, y


def _random_rows(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random symmetric feature rows (not from trajectories), per-block scales, soft labels."""
    rng = np.random.default_rng(seed)
    blocks = []
    for m, scale in ((NX, 1.0), (NU, 10.0), (NX, 0.1)):
        X = rng.normal(size=(n, m, m))
        blocks.append(scale * (X + X.transpose(0, 2, 1)).reshape(n, -1))
    fS = np.concatenate(blocks, axis=1)
    y = rng.choice([0.0, 0.3, 0.5, 1.0], size=n)
    return np.zeros_like(fS), fS, y


def _objective(w, fT, fS, y, rho, s=None) -> float:
    """F(w) of eq:learn:prob in plain numpy (the independent reference)."""
    z = (fS - fT) @ w
    s = np.ones_like(y) if s is None else s
    trace = sum(np.trace(M) for M in _blocks_of(w))
    return float(np.sum(s * (np.logaddexp(0.0, z) - y * z)) / np.sum(s) + rho * trace)


def _blocks_of(w):
    return (
        w[: NX * NX].reshape(NX, NX),
        w[NX * NX : NX * NX + NU * NU].reshape(NU, NU),
        w[NX * NX + NU * NU :].reshape(NX, NX),
    )


def _cvxpy_fit(fT, fS, y, rho, diagonal=False):
    """The same problem in CVXPY (exponential cones for the log-loss, PSD cones), Clarabel."""
    G = fS - fT
    n = len(y)
    offsets = np.cumsum([0, NX * NX, NU * NU, NX * NX])
    z, mats = 0, []
    for k, m in enumerate((NX, NU, NX)):
        cols = G[:, offsets[k] : offsets[k + 1]]
        if diagonal:
            d = cp.Variable(m, nonneg=True)
            z = z + cols[:, np.arange(m) * (m + 1)] @ d
            mats.append(cp.diag(d))
        else:
            M = cp.Variable((m, m), PSD=True)
            z = z + cols @ cp.vec(M, order="C")
            mats.append(M)
    loss = cp.sum(cp.logistic(z) - cp.multiply(y, z)) / n
    problem = cp.Problem(cp.Minimize(loss + rho * sum(cp.trace(M) for M in mats)))
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    values = [np.asarray(M.value, dtype=float) for M in mats]
    return problem.status, np.concatenate([0.5 * (M + M.T).ravel() for M in values])


@pytest.mark.parametrize("diagonal", [False, True])
@pytest.mark.parametrize(("n", "noise"), [(40, 1.0), (40, None), (300, 1.0)])
def test_certified_gap_on_plant_data(diagonal, n, noise):
    fT, fS, y = _plant_pairs(n, seed=n, noise=noise)
    r = fit(fT, fS, y, rho=1e-4, diagonal=diagonal)
    assert r.converged
    assert r.rel_gap <= 1e-6
    assert r.stationarity == 0.0
    assert r.complementarity == pytest.approx(r.gap, rel=1e-6)
    assert r.loss == pytest.approx(_objective(r.w, fT, fS, y, 1e-4), abs=1e-12)
    for M in (r.Q, r.R, r.P):
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 0.0
        if diagonal:
            np.testing.assert_array_equal(M, np.diag(np.diag(M)))


def test_certified_gap_on_random_rows_soft_labels_and_a_cv_grid():
    fT, fS, y = _random_rows(50, seed=1)
    rho = np.logspace(-6, 1, 6)  # K = 6 as in test_fit_many_equals_the_individual_fits
    folds = np.arange(50) % 2
    W = np.stack([(folds != k % 2).astype(float) for k in range(rho.size)])
    for r in fit_many(fT, fS, y, W, rho):
        assert r.converged, (r.rho, r.iterations)
        assert r.rel_gap <= 1e-6


def test_gap_bounds_the_suboptimality_of_an_unfinished_fit():
    """The certificate is an upper bound on F(w) - F* also far from the optimum (beta < 1)."""
    fT, fS, y = _plant_pairs(40, seed=3)
    best = fit(fT, fS, y, rho=1e-4, gap_tol=1e-11)
    for iters in (1, 2, 4, 6):
        r = fit(fT, fS, y, rho=1e-4, max_iter=iters)
        assert not r.converged
        assert r.loss - best.loss <= r.gap + 1e-12
        assert r.loss - r.gap <= best.loss  # the dual value is a lower bound on F*


def test_dual_value_bounds_random_feasible_points():
    fT, fS, y = _plant_pairs(40, seed=4)
    r = fit(fT, fS, y, rho=1e-3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        mats = []
        for m, M in zip((NX, NU, NX), (r.Q, r.R, r.P), strict=True):
            X = rng.normal(size=(m, m))
            mats.append(M + 10.0 ** rng.uniform(-3, 1) * (X @ X.T))
        w = np.concatenate([M.ravel() for M in mats])
        assert _objective(w, fT, fS, y, 1e-3) >= r.loss - r.gap


@pytest.mark.parametrize("diagonal", [False, True])
@pytest.mark.parametrize("noise", [1.0, None])
def test_same_theta_from_any_start_and_row_order(diagonal, noise):
    fT, fS, y = _plant_pairs(40, seed=5, noise=noise)
    base = fit(fT, fS, y, rho=1e-4, diagonal=diagonal)
    rng = np.random.default_rng(1)
    for trial in range(4):
        mats = []
        for m in (NX, NU, NX):
            X = rng.normal(size=(m, m)) * 10.0 ** rng.uniform(-3, 3)
            mats.append(X @ X.T)
        r = fit(fT, fS, y, rho=1e-4, diagonal=diagonal, init=Theta(*mats))
        np.testing.assert_allclose(r.w, base.w, rtol=0, atol=1e-8, err_msg=f"start {trial}")
        perm = rng.permutation(y.size)
        r = fit(fT[perm], fS[perm], y[perm], rho=1e-4, diagonal=diagonal)
        np.testing.assert_allclose(r.w, base.w, rtol=0, atol=1e-8, err_msg=f"order {trial}")


@pytest.mark.parametrize("diagonal", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_agrees_with_cvxpy_clarabel(diagonal, seed):
    fT, fS, y = _plant_pairs(20, seed=seed, noise=1.0 if seed else None)
    status, w_ref = _cvxpy_fit(fT, fS, y, rho=1e-3, diagonal=diagonal)
    assert status == cp.OPTIMAL
    F_ref = _objective(w_ref, fT, fS, y, 1e-3)
    r = fit(fT, fS, y, rho=1e-3, diagonal=diagonal, gap_tol=1e-11)
    assert r.rel_gap <= 1e-10
    assert F_ref >= r.loss - r.gap - 1e-12  # our lower bound holds at Clarabel's point
    assert r.loss <= F_ref + 1e-9  # and we are at least as good as Clarabel
    scale = np.max(np.abs(r.w))
    assert np.max(np.abs(r.w - w_ref)) <= 1e-5 * scale  # theta to Clarabel's accuracy
    default = fit(fT, fS, y, rho=1e-3, diagonal=diagonal)  # gap 1e-8 on the central path
    assert abs(default.loss - F_ref) <= 2e-8
    assert np.max(np.abs(default.w - w_ref)) <= 1e-3 * scale


def test_not_worse_than_the_factor_surrogate_fit():
    """Same objective (rho ||L||^2 = rho tr), so the certified optimum is never above it."""
    fT, fS, y = _plant_pairs(40, seed=6)
    r = fit(fT, fS, y, rho=1e-4)
    for seed in range(2):
        sur = PreferenceSurrogate(reg=1e-4, adam_steps=300).fit(fT, fS, y, key=seed)
        assert _objective(sur.weights_, fT, fS, y, 1e-4) == pytest.approx(sur.loss_, rel=1e-9)
        assert r.loss <= sur.loss_ + 1e-12
        assert sur.loss_ - r.loss >= -r.gap


def test_fit_many_equals_the_individual_fits():
    fT, fS, y = _plant_pairs(40, seed=7)
    rng = np.random.default_rng(2)
    folds = rng.permutation(40) % 3
    rho = np.array([1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0])
    W = np.stack([(folds != k % 3).astype(float) for k in range(6)])
    W[5] = rng.integers(0, 3, size=40)  # a bootstrap resample
    batch = fit_many(fT, fS, y, W, rho)
    for k, r in enumerate(batch):
        single = fit(fT, fS, y, rho=rho[k], weights=W[k])
        np.testing.assert_allclose(r.w, single.w, rtol=0, atol=1e-9)
        assert r.loss == pytest.approx(single.loss, abs=1e-13)


def test_zero_weights_equal_dropping_rows_and_counts_equal_copies():
    fT, fS, y = _plant_pairs(40, seed=8)
    s = np.ones(40)
    s[::3] = 0.0
    keep = s > 0
    dropped = fit(fT[keep], fS[keep], y[keep], rho=1e-4)
    np.testing.assert_allclose(fit(fT, fS, y, rho=1e-4, weights=s).w, dropped.w, atol=1e-9)
    counts = np.arange(40) % 3
    copies = np.repeat(np.arange(40), counts)
    r = fit(fT[copies], fS[copies], y[copies], rho=1e-4)
    np.testing.assert_allclose(fit(fT, fS, y, rho=1e-4, weights=counts).w, r.w, atol=1e-9)


def test_without_terminal_block_p_is_zero_and_x_n_is_ignored():
    fT, fS, y = _plant_pairs(40, seed=9)
    r = fit(fT, fS, y, rho=1e-4, terminal=False)
    assert r.converged
    assert r.rel_gap <= 1e-6
    np.testing.assert_array_equal(r.P, np.zeros((NX, NX)))
    fS2 = fS.copy()
    fS2[:, NX * NX + NU * NU :] += 5.0  # x_N statistics change nothing without P
    np.testing.assert_allclose(fit(fT, fS2, y, rho=1e-4, terminal=False).w, r.w, atol=1e-9)


def test_fit_rows_and_log_likelihood():
    fT, fS, y = _plant_pairs(40, seed=10)
    r = fit(fT, fS, y, rho=1e-4)
    (rows,) = fit_rows(fS - fT, y, np.ones((1, 40)), 1e-4, Model(NX, NU))
    np.testing.assert_allclose(rows.w, r.w, atol=1e-12)
    ll = log_likelihood(r, fT, fS, y)
    assert -ll == pytest.approx(r.loss - 1e-4 * (np.trace(r.Q) + np.trace(r.R) + np.trace(r.P)))
    mask = (np.arange(40) % 4 == 0).astype(float)
    z = (fS - fT) @ r.w
    log_p, log_q = -np.logaddexp(0.0, -z), -np.logaddexp(0.0, z)  # log P(T), log P(S)
    direct = np.mean((y * log_p + (1 - y) * log_q)[mask > 0])
    assert log_likelihood(r, fT, fS, y, mask) == pytest.approx(direct, rel=1e-10)
    assert log_likelihood(r, fT, fS, y, mask, mean=False) == pytest.approx(10 * direct)
    assert r.theta(1e-9).R[0, 0] == r.R[0, 0] + 1e-9


def test_recovers_the_ground_truth_direction_from_many_labels():
    fT, fS, y = _plant_pairs(300, seed=11, noise=1.0)
    r = fit(fT, fS, y, rho=1e-4)
    G = fS - fT
    agree = np.mean(np.sign(G @ r.w) == np.sign(G @ TRUE_W))
    assert agree > 0.9


def test_no_recompilation_within_a_capacity_bucket():
    fT, fS, y = _plant_pairs(60, seed=12)
    fit(fT[:50], fS[:50], y[:50], rho=1e-4)
    before = convex_fit.trace_counts().get("fit_batch", 0)
    fit(fT[:33], fS[:33], y[:33], rho=1e-3)
    fit(fT, fS, y, rho=1e-2, init=Theta(np.eye(NX), np.eye(NU), np.eye(NX)))
    assert convex_fit.trace_counts().get("fit_batch", 0) == before


def test_rejects_invalid_input():
    fT, fS, y = _plant_pairs(10, seed=13)
    with pytest.raises(ValueError, match="rho"):
        fit(fT, fS, y, rho=0.0)
    with pytest.raises(ValueError, match="weights"):
        fit(fT, fS, y, weights=-np.ones(10))
    with pytest.raises(ValueError, match="labels"):
        fit(fT, fS, 2.0 * y)
    with pytest.raises(ValueError, match="shape"):
        fit(fT, fS[:5], y)
    with pytest.raises(ValueError, match="init"):
        fit(fT, fS, y, init=(np.eye(3), np.eye(NU), np.eye(NX)))


def test_trajectory_features_match():
    """The solver's rows are `surrogate.features` differences (same w layout as Theta)."""
    rng = np.random.default_rng(14)
    t = Trajectory(x=rng.normal(size=(4, NX)), u=rng.normal(size=(3, NU)))
    fT, fS, y = _plant_pairs(20, seed=14)
    r = fit(fT, fS, y, rho=1e-3)
    th = r.theta()
    direct = sum(t.x[i] @ th.Q @ t.x[i] + t.u[i] @ th.R @ t.u[i] for i in range(3))
    direct += t.x[-1] @ th.P @ t.x[-1]
    assert r.sigma(features(t)) == pytest.approx(direct, rel=1e-12)
