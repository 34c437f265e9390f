"""Trajectory metrics of the paper's preference criterion: settling time and max |u|_inf."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias, cast, overload

import numpy as np
import numpy.typing as npt

from prefmpc_learner.trajectory import Trajectory

# one trajectory, a sequence of them, or outputs y (..., N+1, ny) as an array
TrajectoriesOrOutputs: TypeAlias = "Trajectory | Sequence[Trajectory] | npt.ArrayLike"

__all__ = ["EPS", "max_abs_u", "settling_time"]

EPS = 0.05
"""Settling threshold epsilon of the paper (Section 4)."""


def _outputs(traj_or_y: TrajectoriesOrOutputs, C: npt.ArrayLike | None) -> np.ndarray:
    """Outputs y_i = C x_i as an array (..., N+1, ny)."""
    if isinstance(traj_or_y, Trajectory):
        traj_or_y = [traj_or_y]
        single = True
    else:
        single = False
    if isinstance(traj_or_y, Sequence) and traj_or_y and isinstance(traj_or_y[0], Trajectory):
        if C is None:
            raise ValueError("C is required to compute outputs from trajectories")
        trajectories = cast("Sequence[Trajectory]", traj_or_y)  # (their first is one)
        y = np.stack([t.x for t in trajectories]) @ np.asarray(C, dtype=float).T
        return y[0] if single else y
    y = np.asarray(traj_or_y, dtype=float)
    return y if C is None else y @ np.asarray(C, dtype=float).T


@overload
def settling_time(
    traj_or_y: Trajectory, C: npt.ArrayLike | None = ..., eps: float = ...
) -> int: ...
@overload
def settling_time(
    traj_or_y: TrajectoriesOrOutputs, C: npt.ArrayLike | None = ..., eps: float = ...
) -> int | np.ndarray: ...
def settling_time(
    traj_or_y: TrajectoriesOrOutputs, C: npt.ArrayLike | None = None, eps: float = EPS
) -> int | np.ndarray:
    """Output settling time kappa_eps (Section 4 and its footnote).

    kappa = min { i in {0, ..., N} : ||y_l||_2 <= eps for all l in {i, ..., N} },
    where y_l = C x_l and N is the number of steps (inputs); the index runs over x_0..x_N.
    If no such i exists (||y_N|| > eps) kappa = N, the paper's "does not converge within N".
    Hence a trajectory that is within eps only at x_N also gets N: both cases coincide.

    Args:
        traj_or_y: a `Trajectory`, a sequence of trajectories (same N), or an output array of
            shape (N+1, ny) or (batch, N+1, ny); with ``C`` an array is read as states instead.
        C: output matrix (ny, nx); required for trajectories.
        eps: threshold epsilon.

    Returns:
        int for one trajectory, an int array (batch,) for a batch.
    """
    y = _outputs(traj_or_y, C)
    n = y.shape[-2] - 1
    ok = np.linalg.norm(y, axis=-1) <= eps
    # tail[..., i] is True iff ok[..., l] holds for every l >= i
    tail = np.flip(np.logical_and.accumulate(np.flip(ok, -1), axis=-1), -1)
    kappa = np.minimum(n + 1 - tail.sum(axis=-1), n)
    return int(kappa) if kappa.ndim == 0 else kappa.astype(int)


def max_abs_u(traj_or_u):
    """max_i ||u_i||_inf of a trajectory (float) or of a batch (sequence or (batch, N, nu))."""
    if isinstance(traj_or_u, Trajectory):
        return float(np.max(np.abs(traj_or_u.u)))
    if isinstance(traj_or_u, Sequence) and traj_or_u and isinstance(traj_or_u[0], Trajectory):
        return np.array([np.max(np.abs(t.u)) for t in traj_or_u])
    u = np.abs(np.asarray(traj_or_u, dtype=float))
    return float(u.max()) if u.ndim == 2 else u.max(axis=(-2, -1))
