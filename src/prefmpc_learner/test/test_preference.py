"""Tests of prefmpc_learner.labellers.paper (eq:results:complex:prefFunc)."""

import numpy as np
import pytest

from prefmpc_learner.labellers.paper import PreferenceFunction, prefer, preference_from_scores
from prefmpc_learner.trajectory import Trajectory

C = np.array([[1.0]])


def _traj(y, umax):
    y = np.asarray(y, dtype=float)[:, None]
    u = np.zeros((y.shape[0] - 1, 1))
    u[0, 0] = -umax
    return Trajectory(x=y, u=u)


FAST_SMALL = _traj([1.0, 0.0, 0.0, 0.0], 0.5)  # kappa 1
FAST_BIG = _traj([1.0, 0.0, 0.0, 0.0], 1.5)  # kappa 1
SLOW = _traj([1.0, 1.0, 0.0, 0.0], 0.1)  # kappa 2


def test_prefer_settling_time_first():
    assert prefer(FAST_BIG, SLOW, C) == 1
    assert prefer(SLOW, FAST_BIG, C) == 0


def test_prefer_tie_break_by_max_abs_u():
    assert prefer(FAST_SMALL, FAST_BIG, C) == 1
    assert prefer(FAST_BIG, FAST_SMALL, C) == 0
    assert prefer(FAST_SMALL, FAST_SMALL, C) == 1  # <= : exact tie prefers the first


def test_preference_from_scores_vectorized():
    p = preference_from_scores([1, 2, 3, 3], [0.1, 0.1, 0.5, 0.6], [2, 1, 3, 3], [0, 0, 0.6, 0.5])
    np.testing.assert_array_equal(p, [1, 0, 1, 0])


def test_oracle_default_is_deterministic_pi():
    oracle = PreferenceFunction(C)
    assert not oracle.noisy
    for T, S in [
        (FAST_BIG, SLOW),
        (SLOW, FAST_BIG),
        (FAST_SMALL, FAST_BIG),
        (FAST_BIG, FAST_SMALL),
    ]:
        assert oracle(T, S) == prefer(T, S, C)


def test_noisy_teacher_needs_rng_and_validates():
    with pytest.raises(ValueError, match="Generator"):
        PreferenceFunction(C, beta=1.0)
    with pytest.raises(ValueError, match="flip_prob"):
        PreferenceFunction(C, flip_prob=2.0, rng=np.random.default_rng(0))


def test_flip_prob_one_inverts_every_label():
    oracle = PreferenceFunction(C, flip_prob=1.0, rng=np.random.default_rng(0))
    assert oracle(FAST_BIG, SLOW) == 0
    assert oracle(FAST_SMALL, FAST_BIG) == 0


def test_tie_band_lets_max_u_decide():
    oracle = PreferenceFunction(C, tie_band=1.0)
    assert oracle(SLOW, FAST_BIG) == 1  # |dk| = 1 <= band: SLOW has the smaller |u|


def test_bradley_terry_rate_and_seed():
    kT, kS = np.full(20000, 3), np.full(20000, 4)  # dk = 1
    a = PreferenceFunction(C, beta=2.0, rng=np.random.default_rng(7)).compare_scores(kT, 0, kS, 0)
    b = PreferenceFunction(C, beta=2.0, rng=np.random.default_rng(7)).compare_scores(kT, 0, kS, 0)
    np.testing.assert_array_equal(a, b)
    assert a.mean() == pytest.approx(1 / (1 + np.exp(-2.0)), abs=0.01)
    # ties on kappa stay deterministic under Bradley-Terry
    tie = PreferenceFunction(C, beta=2.0, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(tie.compare_scores(kT, 0.1, kT, 0.2), 1)
