"""Tests of prefmpc_learner.loop.distances (eq:euclidean_traj_dist ... eq:acquisition)."""

import numpy as np
import pytest
from scipy.special import expit

from prefmpc_learner.loop.distances import (
    DIVERSITY_VARIANTS,
    acquisition,
    combine_diversity,
    distance_matrix,
    diversity,
    intra_pair_distance,
    log_uncertainty,
    pair_distance,
    pair_distance_matrix,
    trajectory_distance,
    trajectory_matrix,
    uncertainty,
)
from prefmpc_learner.trajectory import Trajectory


def _t(x, u):
    return Trajectory(x=np.asarray(x, float)[:, None], u=np.asarray(u, float)[:, None])


# N = 1, nx = nu = 1: d = (x0 - x0')^2 + (x1 - x1')^2 + (u0 - u0')^2
A = _t([0, 0], [0])
B = _t([1, 0], [0])
C = _t([0, 2], [1])
E = _t([1, 1], [1])


def test_trajectory_distance_by_hand():
    assert trajectory_distance(A, B) == 1.0
    assert trajectory_distance(A, C) == 5.0
    assert trajectory_distance(B, C) == 6.0
    assert trajectory_distance(C, E) == 2.0


def test_pair_distance_by_hand():
    # (A, B) vs (C, E): straight d(A,C) + d(B,E) = 5 + 2 = 7, crossed d(A,E) + d(B,C) = 3 + 6
    assert pair_distance((A, B), (C, E)) == 7.0
    assert pair_distance((A, B), (B, A)) == 0.0
    assert pair_distance((A, B), (A, B)) == 0.0


def test_distance_matrix_matches_exact():
    rng = np.random.default_rng(0)
    F = rng.normal(size=(30, 12))
    G = rng.normal(size=(7, 12))
    exact = ((F[:, None] - G[None]) ** 2).sum(-1)
    np.testing.assert_allclose(distance_matrix(F, G), exact, atol=1e-12)
    D = distance_matrix(F)
    np.testing.assert_allclose(D, ((F[:, None] - F[None]) ** 2).sum(-1), atol=1e-12)
    assert np.all(np.diag(D) == 0.0)


def test_pair_matrix_diversity_intra_match_scalar_versions():
    trajs = [A, B, C, E]
    D = distance_matrix(trajectory_matrix(trajs))
    np.testing.assert_allclose(D[0, 2], trajectory_distance(A, C))
    cand = np.array([[0, 1], [2, 3], [1, 2]])
    lab = np.array([[0, 2], [3, 1]])
    M = pair_distance_matrix(D, cand, lab)
    for i, (a, b) in enumerate(cand):
        for j, (c, e) in enumerate(lab):
            assert M[i, j] == pytest.approx(
                pair_distance((trajs[a], trajs[b]), (trajs[c], trajs[e]))
            )
    np.testing.assert_allclose(diversity(D, cand, lab), M.min(axis=1))
    np.testing.assert_allclose(intra_pair_distance(D, cand), [1.0, 2.0, 6.0])
    assert np.all(np.isinf(diversity(D, cand, np.empty((0, 2)))))


def test_uncertainty_is_the_stable_form_of_eq_uncertainty():
    z = np.array([0.0, -2.0, 1.5, 30.0])
    literal = 0.5 - np.abs(expit(z) - 0.5)
    np.testing.assert_allclose(uncertainty(z), literal, rtol=1e-12, atol=1e-15)
    # the literal form is exactly 0 beyond |z| ~ 37; the stable form keeps the ordering
    far = np.array([40.0, 60.0, -80.0])
    assert np.all(0.5 - np.abs(expit(far) - 0.5) == 0.0)
    assert np.all(uncertainty(far) > 0.0)
    np.testing.assert_allclose(log_uncertainty(far), -np.abs(far), rtol=1e-12)
    assert np.argsort(-log_uncertainty(far)).tolist() == [0, 1, 2]


def test_acquisition_variants_in_the_log_domain():
    z = np.array([0.0, np.log(9.0)])  # P = 0.5 and 0.9
    Dp = np.array([2.0, 3.0])
    d = np.array([1.0, 4.0])
    U = np.array([0.5, 0.1])
    expected = {"Dp+d": Dp + d, "Dp": Dp, "d": d, "Dp*d": Dp * d, "1": np.ones(2)}
    assert set(expected) == set(DIVERSITY_VARIANTS)
    for variant, Dk in expected.items():
        np.testing.assert_allclose(combine_diversity(Dp, d, variant), Dk)
        np.testing.assert_allclose(acquisition(z, Dp, d, variant), np.log(U * Dk))
    # where U underflows, D^k still orders the pairs
    far = np.array([100.0, 100.0])
    assert np.argmax(acquisition(far, Dp, d, "Dp+d")) == 1
    assert acquisition(np.zeros(1), np.zeros(1), np.zeros(1), "Dp+d")[0] == -np.inf
    with pytest.raises(ValueError, match="unknown"):
        combine_diversity(Dp, d, "bogus")
