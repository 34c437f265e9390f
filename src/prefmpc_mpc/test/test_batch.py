"""Tests of prefmpc_mpc.batch: the batched exact closed loop against the per-step MPC path
(MPC + simulate), an independent box-QP solver, and itself (determinism, batch independence)."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from prefmpc_learner.loop.problem import random_diagonal_theta
from prefmpc_learner.trajectory import BatchTrajectories, Trajectory, simulate, simulate_batch
from prefmpc_mpc.batch import BatchMPC
from prefmpc_mpc.mpc import MPC
from prefmpc_mpc.qp import condensed_qp, prediction_matrices
from prefmpc_mpc.theta import Theta
from prefmpc_plant.model import oscillating_masses

N = 30
STEPS = 30
TOL = 1e-9
KINDS = ("c0", "full", "r_tiny_low_rank_q", "r_tiny_low_rank_p", "r_tiny_p_zero")


@pytest.fixture(scope="module")
def plant():
    return oscillating_masses()


def _theta(kind: str, rng: np.random.Generator) -> Theta:
    """C^0 draws, random full PSD Q/P, and learned-like ill-conditioned ones (R = 1e-9 I with a
    low-rank Q or P, or P = 0)."""
    if kind == "c0":
        return random_diagonal_theta(6, 2, rng, (-2.0, 2.0))
    L = rng.normal(size=(6, 6))
    V = rng.normal(size=(6, int(rng.integers(1, 4))))
    tiny = 1e-9 * np.eye(2)
    if kind == "full":
        Lr = rng.normal(size=(2, 2))
        M = rng.normal(size=(6, 6))
        return Theta(Q=L @ L.T, R=Lr @ Lr.T + 0.01 * np.eye(2), P=M @ M.T)
    if kind == "r_tiny_low_rank_q":
        return Theta(Q=V @ V.T, R=tiny, P=L @ L.T)
    if kind == "r_tiny_low_rank_p":
        return Theta(Q=L @ L.T, R=tiny, P=V @ V.T)
    if kind == "r_tiny_p_zero":
        return Theta(Q=L @ L.T, R=tiny, P=np.zeros((6, 6)))
    raise ValueError(kind)


class _RecordingMPC(MPC):
    """The per-step MPC, recording per tick whether its active-set step certified the QP
    (OSQP's own solution is used otherwise, and is not exact)."""

    def solve(self, x):
        self._exact = False
        sol = super().solve(x)
        self.ticks.append(self._exact)
        return sol

    def _active_set(self, x, z, y):
        out = super()._active_set(x, z, y)
        self._exact = bool(out)  # (U, y) or None, True or False, across versions
        return out


def _per_step(plant, theta, x0s):
    """(x, u, certified) of MPC + simulate for every row of x0s."""
    mpc = _RecordingMPC(plant, theta, N)
    xs, us, ok = [], [], []
    for x0 in x0s:
        mpc.ticks = []
        traj = simulate(plant, mpc, x0, STEPS)
        xs.append(traj.x)
        us.append(traj.u)
        ok.append(len(mpc.ticks) == STEPS and all(mpc.ticks))
    return np.array(xs), np.array(us), np.array(ok)


def test_qp_data_is_the_mpcs_bit_for_bit(plant):
    rng = np.random.default_rng(0)
    Phi, Gamma = prediction_matrices(plant.A, plant.B, N)
    for kind in KINDS:
        theta = _theta(kind, rng)
        P, F2 = condensed_qp(Phi, Gamma, theta, N)
        mpc = MPC(plant, theta, N)
        np.testing.assert_array_equal(P, mpc._box.P)
        np.testing.assert_array_equal(F2, mpc._box.F2)


def test_active_set_laws_are_the_mpcs_reduced_solves_bit_for_bit(plant):
    """The stacked solves of new active sets equal BoxQP._region's arithmetic (HEAD: P restricted
    to the free inputs by np.ix_, rhs -(F2_free, P_free,fixed h_fixed), np.linalg.solve)."""
    rng = np.random.default_rng(1)
    for kind in KINDS:
        bm = BatchMPC(plant, _theta(kind, rng), N)
        P, F2 = bm._Pd, bm._F2
        for n_fixed in (0, 3, 30, 60):
            sides = np.zeros((6, 2 * N), dtype=np.int8)
            for side in sides:
                at = rng.choice(2 * N, n_fixed, replace=False)
                side[at] = rng.choice(np.array([-1, 1], dtype=np.int8), n_fixed)
            Gh, ok = bm._solve(sides)
            assert ok.all()
            for side, law in zip(sides, Gh, strict=True):
                free, fixed = side == 0, side != 0
                h = np.where(side > 0, 2.0, np.where(side < 0, -2.0, 0.0))
                ref = np.zeros((2 * N, 7))
                ref[:, 6] = h
                if free.any():
                    rhs = np.empty((int(free.sum()), 7))
                    rhs[:, :-1] = F2[free]
                    rhs[:, -1] = P[np.ix_(free, fixed)] @ h[fixed]
                    ref[free] = np.linalg.solve(P[np.ix_(free, free)], -rhs)
                np.testing.assert_array_equal(law, ref)


@pytest.mark.parametrize("scale", [1.0, 8.0], ids=["x0_box", "saturating"])
@pytest.mark.parametrize("kind", KINDS)
def test_equals_the_per_step_path_wherever_both_certify(plant, kind, scale):
    rng = np.random.default_rng(10 * KINDS.index(kind) + int(scale))
    compared = total = saturated = 0
    worst = 0.0
    for _ in range(4):
        theta = _theta(kind, rng)
        x0s = plant.sample_x0(rng, 10) * scale
        batch = BatchMPC(plant, theta, N).rollout(x0s, STEPS)
        x, u, ok = _per_step(plant, theta, x0s)
        both = ok & batch.certified
        compared += int(both.sum())
        total += len(x0s)
        saturated += int(np.sum(np.abs(batch.u[both]).max(axis=2) == 2.0))
        if both.any():
            worst = max(
                worst,
                float(np.abs(batch.x[both] - x[both]).max()),
                float(np.abs(batch.u[both] - u[both]).max()),
            )
        # A member the batch gave up is exactly the per-step path.
        np.testing.assert_array_equal(batch.x[batch.fallback], x[batch.fallback])
    assert worst <= TOL, f"max |batch - per-step| = {worst:.3g}"
    assert compared >= 0.75 * total, f"only {compared}/{total} members certified by both"
    if scale > 1.0:
        assert saturated >= 2 * compared  # the input bounds were active for many steps


def _bvls_first_input(P, F2, x, lo, hi):
    """u_0 of the box QP min 0.5 U'PU + (F2 x)'U by scipy's bounded-variable least squares:
    an independent exact active-set method on ||L'U + L^-1 q||^2 (P = L L')."""
    L = scipy.linalg.cholesky(P, lower=True)
    q = F2 @ x
    res = scipy.optimize.lsq_linear(
        L.T, -scipy.linalg.solve_triangular(L, q, lower=True), (lo, hi), method="bvls", tol=1e-14
    )
    return res.x[:2]


@pytest.mark.parametrize("kind", ["c0", "full"])
def test_inputs_are_the_exact_box_qp_minimisers(plant, kind):
    rng = np.random.default_rng(3)
    Phi, Gamma = prediction_matrices(plant.A, plant.B, N)
    lo, hi = np.full(2 * N, -2.0), np.full(2 * N, 2.0)
    n_active = 0
    for _ in range(3):
        theta = _theta(kind, rng)
        P, F2 = condensed_qp(Phi, Gamma, theta, N)
        x0s = plant.sample_x0(rng, 4) * 6.0
        batch = BatchMPC(plant, theta, N).rollout(x0s, 12)
        assert batch.certified.all()
        for i in range(len(x0s)):
            for t in range(0, 12, 3):
                ref = _bvls_first_input(P, F2, batch.x[i, t], lo, hi)
                scale = max(1.0, float(np.abs(ref).max()))
                np.testing.assert_allclose(batch.u[i, t], ref, atol=1e-7 * scale)
                n_active += int(np.any(np.abs(ref) >= 2.0 - 1e-12))
    assert n_active >= 5


def test_fallback_is_reported_and_is_the_per_step_path(plant):
    rng = np.random.default_rng(11)
    theta = _theta("r_tiny_low_rank_q", rng)
    x0s = np.concatenate([plant.sample_x0(rng, 6), plant.sample_x0(rng, 6) * 8.0])
    starved = BatchMPC(plant, theta, N, max_iter=1, rescue=False).rollout(x0s, STEPS)
    assert starved.n_fallback > 0
    fb = starved.fallback
    np.testing.assert_array_equal(starved.certified, ~fb)
    assert np.all(starved.fallback_step[fb] >= 0)
    assert np.all(starved.fallback_step[~fb] == -1)
    for i in np.flatnonzero(fb):
        assert np.all(starved.iterations[i, starved.fallback_step[i] + 1 :] == 0)
        traj = simulate(plant, MPC(plant, theta, N), x0s[i], STEPS)
        np.testing.assert_array_equal(starved.x[i], traj.x)
        np.testing.assert_array_equal(starved.u[i], traj.u)
    # The members it did certify equal the default batch's (same exact solutions).
    full = BatchMPC(plant, theta, N).rollout(x0s, STEPS)
    assert full.n_fallback < starved.n_fallback
    both = ~fb & full.certified
    assert both.any()
    np.testing.assert_allclose(starved.x[both], full.x[both], rtol=0, atol=TOL)


def test_rescue_certifies_what_pdas_alone_does_not(plant):
    rng = np.random.default_rng(12)
    theta = _theta("r_tiny_low_rank_q", rng)
    x0s = plant.sample_x0(rng, 12) * 8.0
    alone = BatchMPC(plant, theta, N, max_iter=1, rescue=False).rollout(x0s, STEPS)
    rescued = BatchMPC(plant, theta, N, max_iter=1).rollout(x0s, STEPS)
    assert rescued.rescued > 0
    assert rescued.admm_iterations > 0
    assert rescued.n_fallback < alone.n_fallback
    x, u, ok = _per_step(plant, theta, x0s)
    both = ok & rescued.certified
    assert both.sum() >= 6
    np.testing.assert_allclose(rescued.x[both], x[both], rtol=0, atol=TOL)
    np.testing.assert_allclose(rescued.u[both], u[both], rtol=0, atol=TOL)


def test_deterministic_and_independent_of_the_batch(plant):
    rng = np.random.default_rng(13)
    theta = _theta("r_tiny_p_zero", rng)
    x0s = np.concatenate([plant.sample_x0(rng, 20), plant.sample_x0(rng, 20) * 6.0])
    bm = BatchMPC(plant, theta, N)
    a = bm.rollout(x0s, STEPS)
    b = bm.rollout(x0s, STEPS)  # warm cache
    c = BatchMPC(plant, theta, N, max_regions=16).rollout(x0s, STEPS)  # cache restarts
    for r in (b, c):
        np.testing.assert_array_equal(a.x, r.x)
        np.testing.assert_array_equal(a.u, r.u)
        np.testing.assert_array_equal(a.fallback, r.fallback)
    assert b.new_regions == 0 < a.new_regions
    # A member's trajectory does not depend on the other members.
    perm = rng.permutation(len(x0s))[:7]
    d = BatchMPC(plant, theta, N).rollout(x0s[perm], STEPS)
    np.testing.assert_array_equal(d.x, a.x[perm])
    np.testing.assert_array_equal(d.u, a.u[perm])
    one = BatchMPC(plant, theta, N).rollout(x0s[perm[0]], STEPS)
    np.testing.assert_array_equal(one.x[0], a.x[perm[0]])


def test_rollout_fields_and_plant_step(plant):
    rng = np.random.default_rng(14)
    theta = _theta("c0", rng)
    x0s = plant.sample_x0(rng, 9) * 5.0
    r = BatchMPC(plant, theta, N).rollout(x0s, 17)
    assert r.x.shape == (9, 18, 6)
    assert r.u.shape == (9, 17, 2)
    assert r.iterations.shape == (9, 17)
    np.testing.assert_array_equal(r.x[:, 0], x0s)
    assert np.all(np.abs(r.u) <= 2.0)
    step = np.array([[plant.step(r.x[i, t], r.u[i, t]) for t in range(17)] for i in range(9)])
    np.testing.assert_allclose(r.x[:, 1:], step, rtol=0, atol=1e-14)
    stats = r.active_set_iterations
    assert stats["max"] >= stats["mean"] >= 1.0
    assert 0.0 < stats["first_guess"] <= 1.0
    assert r.n_fallback == 0
    assert BatchMPC(plant, theta, N).rollout(x0s, 0).x.shape == (9, 1, 6)


def test_simulate_batch_returns_trajectories(plant):
    rng = np.random.default_rng(15)
    theta = _theta("full", rng)
    x0s = plant.sample_x0(rng, 5)
    out = simulate_batch(plant, theta, x0s, 20, horizon=N, name="c3", theta_version=7)
    assert isinstance(out, BatchTrajectories)
    assert len(out) == 5
    assert out.n_fallback == 0
    ref = BatchMPC(plant, theta, N).rollout(x0s, 20)
    for i, traj in enumerate(out):
        assert isinstance(traj, Trajectory)
        assert (traj.controller, traj.theta_version, traj.n_steps) == ("c3", 7, 20)
        np.testing.assert_array_equal(traj.x, ref.x[i])
        np.testing.assert_array_equal(out[i].u, ref.u[i])


def test_rejects_state_bounds_and_bad_inputs(plant):
    theta = Theta.diagonal(np.ones(6), np.ones(2))
    boxed = dataclasses.replace(
        plant, x_min=np.full(6, -1.0), x_max=np.full(6, 1.0), x0_min=-0.1 * np.ones(6)
    )
    boxed = dataclasses.replace(boxed, x0_max=0.1 * np.ones(6))
    with pytest.raises(ValueError, match="no state bounds"):
        BatchMPC(boxed, theta, N)
    bm = BatchMPC(plant, theta, N)
    with pytest.raises(ValueError, match="shape"):
        bm.rollout(np.zeros((3, 5)), 4)
    with pytest.raises(ValueError, match="finite"):
        bm.rollout(np.full((2, 6), np.nan), 4)


@pytest.mark.parametrize("name", ["cartpole", "planar_quadrotor"])
def test_a_mujoco_plants_batch_equals_its_per_step_loop(name):
    """The MPC on the linear model, the nonlinear MuJoCo plant stepped by its rollout: the same
    closed loops as MPC + simulate (its step), members that fall included."""
    from prefmpc_plant.nonlinear import left_region
    from prefmpc_plant.registry import plant_by_name

    plant = plant_by_name(name)
    rng = np.random.default_rng(5)
    steps, horizon, fell, compared = 40, 20, 0, 0
    for _ in range(3):
        theta = random_diagonal_theta(plant.nx, plant.nu, rng, (-2.0, 2.0))
        x0s = plant.sample_x0(rng, 12) * 3.0  # beyond X0 too: some runs fall
        batch = BatchMPC(plant, theta, horizon).rollout(x0s, steps)
        mpc = _RecordingMPC(plant, theta, horizon)
        for i, x0 in enumerate(x0s):
            mpc.ticks = []
            traj = simulate(plant, mpc, x0, steps)
            if all(mpc.ticks) and batch.certified[i]:
                np.testing.assert_allclose(batch.x[i], traj.x, atol=1e-8)
                np.testing.assert_allclose(batch.u[i], traj.u, atol=1e-8)
                compared += 1
            fell += left_region(plant, batch.x[i]) is not None
    assert compared >= 30
    if name == "cartpole":
        assert fell > 0  # a fallen pole is one of the compared outcomes
