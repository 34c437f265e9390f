"""Tests of prefmpc_learner.loop.selection."""

import itertools

import numpy as np
import pytest

from prefmpc_learner.loop.distances import (
    acquisition,
    distance_matrix,
    diversity,
    intra_pair_distance,
)
from prefmpc_learner.loop.problem import random_diagonal_theta
from prefmpc_learner.loop.selection import farthest_point, select_pool, select_random


def _geometry(rng, n_traj=12, dim=5):
    F = rng.normal(size=(n_traj, dim))
    return F, distance_matrix(F)


def test_select_pool_single_is_top_acquisition():
    rng = np.random.default_rng(0)
    _, D = _geometry(rng)
    cand = np.array([[0, 1], [2, 3], [4, 5], [6, 7], [8, 9]])
    lab = np.array([[10, 11]])
    prob = rng.normal(size=5)
    for variant in ("Dp+d", "Dp", "d", "Dp*d", "1"):
        a = acquisition(prob, diversity(D, cand, lab), intra_pair_distance(D, cand), variant)
        assert select_pool(prob, D, cand, lab, 1, variant).tolist() == [int(np.argmax(a))]


def test_select_pool_batch_is_diverse_inside_the_batch():
    # trajectories 0..3 at the origin-ish cluster A, 4..5 far away; labeled pair far from all
    F = np.array([[0.0, 0], [1, 0], [0.0, 0.01], [1, 0.01], [0, 5], [1, 5], [50, 50], [51, 50]])
    D = distance_matrix(F)
    cand = np.array([[0, 1], [2, 3], [4, 5]])  # pairs 0 and 1 are near duplicates
    lab = np.array([[6, 7]])
    prob = np.zeros(3)
    a = acquisition(prob, diversity(D, cand, lab), intra_pair_distance(D, cand))
    # without batch diversity, 0 and 1 would be picked
    assert a[0] > a[2]
    assert a[1] > a[2]
    picks = select_pool(prob, D, cand, lab, 2)
    assert picks.tolist() == [0, 2]
    with pytest.raises(ValueError, match="non-empty"):
        select_pool(prob, D, cand, np.empty((0, 2)), 1)


def test_select_random_distinct_and_seeded():
    a = select_random(10, 4, np.random.default_rng(3))
    b = select_random(10, 4, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert len(set(a.tolist())) == 4
    assert select_random(2, 5, np.random.default_rng(0)).size == 2


def test_farthest_point_maximizes_min_distance_over_candidates():
    lo, hi = -np.array([0.2, 0.2, 0.05]), np.array([0.2, 0.2, 0.05])
    existing = np.array([[0.2, 0.2, 0.05], [-0.2, -0.2, -0.05], [0.0, 0.0, 0.0]])
    x = farthest_point(existing, lo, hi, np.random.default_rng(0), n_candidates=500)
    assert np.all(x >= lo)
    assert np.all(x <= hi)
    d = lambda z: ((z - existing) ** 2).sum(1).min()  # noqa: E731
    corners = [lo + np.array(c) * (hi - lo) for c in itertools.product((0, 1), repeat=3)]
    samples = lo + np.random.default_rng(0).random((500, 3)) * (hi - lo)
    assert d(x) == pytest.approx(max(d(z) for z in [*corners, *samples]))
    assert d(x) >= 0.0825 - 1e-12  # corner (-0.2, 0.2, +-0.05): 0.0825 from the origin
    first = farthest_point(np.empty((0, 3)), lo, hi, np.random.default_rng(0))
    np.testing.assert_array_equal(first, lo)


def test_random_diagonal_theta_log_uniform_range():
    rng = np.random.default_rng(1)
    thetas = [random_diagonal_theta(6, 2, rng, (-2.0, 2.0)) for _ in range(50)]
    vals = np.concatenate(
        [np.concatenate([np.diag(t.Q), np.diag(t.R), np.diag(t.P)]) for t in thetas]
    )
    assert vals.min() >= 1e-2
    assert vals.max() <= 1e2
    assert np.mean(vals < 1.0) == pytest.approx(0.5, abs=0.08)
    t = thetas[0]
    assert np.count_nonzero(t.R - np.diag(np.diag(t.R))) == 0
    t.validate(6, 2)
