"""EpisodeRecord: the plant's flat episode arrays become a trajectory, checked for size, finite
values and the theta version of every input."""

import numpy as np
import pytest

from prefmpc_learner.episode_record import EpisodeRecord, MalformedEpisodeError

N, NX, NU = 3, 2, 1


def flat(x=None, u=None, versions=None):
    x = np.arange((N + 1) * NX, dtype=float) if x is None else x
    u = np.arange(N * NU, dtype=float) if u is None else u
    versions = [5] * N if versions is None else versions
    return EpisodeRecord.from_flat(9, N, NX, NU, list(x), list(u), list(versions))


def test_flat_arrays_become_the_trajectory_of_the_expected_version():
    record = flat()
    assert record.mixed_versions(5) == []
    trajectory = record.trajectory("c0_1", 5)
    np.testing.assert_array_equal(trajectory.x, np.arange(8.0).reshape(4, 2))
    np.testing.assert_array_equal(trajectory.u, [[0.0], [1.0], [2.0]])
    assert (trajectory.controller, trajectory.theta_version) == ("c0_1", 5)


def test_inputs_from_another_theta_version_are_reported():
    assert flat(versions=[5, 4, 6]).mixed_versions(5) == [4, 6]


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"x": np.zeros(7)}, "x has 7 values, 3 steps of nx=2, nu=1 need 8"),
        ({"u": np.zeros(4)}, "u has 4 values, 3 steps of nx=2, nu=1 need 3"),
        ({"versions": [5, 5]}, "theta_versions has 2 values"),
        ({"u": [0.0, np.inf, 0.0]}, "non-finite"),
    ],
)
def test_a_record_that_does_not_fit_is_refused_with_a_reason(kwargs, reason):
    with pytest.raises(MalformedEpisodeError, match=reason):
        flat(**kwargs)
