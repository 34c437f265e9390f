"""Trajectory and pair distances, diversity, uncertainty and the acquisition function.

Equations: d (eq:euclidean_traj_dist), d_p (eq:distance_pair), D_p^k (eq:diversity),
U (eq:uncertainty), a = U * D^k (eq:acquisition; compared as log a). Vectorized form: every
trajectory is flattened once to v = (x_0..x_N, u_0..u_{N-1}) so that d(T1, T2) = ||v1 - v2||^2;
the matrix of d between all trajectories is computed once, and pairs are (n, 2) integer arrays
of rows of that matrix, so a whole pool's acquisition is a few array operations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.special import expit, log_expit

from prefmpc_learner.trajectory import Trajectory

__all__ = [
    "DIVERSITY_VARIANTS",
    "acquisition",
    "combine_diversity",
    "distance_matrix",
    "diversity",
    "intra_pair_distance",
    "log_uncertainty",
    "pair_distance",
    "pair_distance_matrix",
    "trajectory_distance",
    "trajectory_matrix",
    "trajectory_vector",
    "uncertainty",
]

DIVERSITY_VARIANTS = ("Dp+d", "Dp", "d", "Dp*d", "1")
"""Choices of D^k(P) in eq:acquisition; "Dp+d" is the paper's recommended default."""


def trajectory_vector(traj: Trajectory) -> np.ndarray:
    """Flat vector (x_0..x_N, u_0..u_{N-1}) of one trajectory."""
    return np.concatenate([traj.x.ravel(), traj.u.ravel()])


def trajectory_matrix(trajs: Sequence[Trajectory]) -> np.ndarray:
    """Flat vectors of trajectories (all of the same N), shape (n, (N+1) nx + N nu)."""
    n = len(trajs)
    if n == 0:
        return np.empty((0, 0))
    x = np.stack([t.x for t in trajs]).reshape(n, -1)
    u = np.stack([t.u for t in trajs]).reshape(n, -1)
    return np.concatenate([x, u], axis=1)


def trajectory_distance(T1: Trajectory, T2: Trajectory) -> float:
    """d(T1, T2) = sum_i ||x_i^1 - x_i^2||^2 + sum_i ||u_i^1 - u_i^2||^2.

    eq:euclidean_traj_dist.
    """
    return float(np.sum((T1.x - T2.x) ** 2) + np.sum((T1.u - T2.u) ** 2))


def distance_matrix(F: np.ndarray, G: np.ndarray | None = None) -> np.ndarray:
    """Matrix of d between rows of F and rows of G (default F), shape (n, m).

    Uses ||a||^2 + ||b||^2 - 2 a.b, clipped at 0 (and an exact zero diagonal when G is F).
    """
    F = np.asarray(F, dtype=float)
    same = G is None
    G = F if same else np.asarray(G, dtype=float)
    sq_f = np.einsum("ij,ij->i", F, F)
    sq_g = sq_f if same else np.einsum("ij,ij->i", G, G)
    D = sq_f[:, None] + sq_g[None, :] - 2.0 * (F @ G.T)
    np.maximum(D, 0.0, out=D)
    if same:
        np.fill_diagonal(D, 0.0)
    return D


def pair_distance(P_T: tuple[Trajectory, Trajectory], P_S: tuple[Trajectory, Trajectory]) -> float:
    """d_p(P_T, P_S) = min{d(T1,S1) + d(T2,S2), d(T1,S2) + d(T2,S1)} (eq:distance_pair)."""
    (T1, T2), (S1, S2) = P_T, P_S
    return min(
        trajectory_distance(T1, S1) + trajectory_distance(T2, S2),
        trajectory_distance(T1, S2) + trajectory_distance(T2, S1),
    )


def pair_distance_matrix(D: np.ndarray, pairs_a: np.ndarray, pairs_b: np.ndarray) -> np.ndarray:
    """d_p between every pair of ``pairs_a`` (na, 2) and of ``pairs_b`` (nb, 2); rows index D."""
    a = np.asarray(pairs_a, dtype=int).reshape(-1, 2)
    b = np.asarray(pairs_b, dtype=int).reshape(-1, 2)
    a1, a2 = a[:, 0:1], a[:, 1:2]
    b1, b2 = b[None, :, 0], b[None, :, 1]
    return np.minimum(D[a1, b1] + D[a2, b2], D[a1, b2] + D[a2, b1])


def diversity(D: np.ndarray, candidates: np.ndarray, labeled: np.ndarray) -> np.ndarray:
    """D_p^k(P) = min over labeled pairs P_T of d_p(P_T, P) (eq:diversity), shape (nc,).

    An empty labeled set gives +inf (minimum over an empty set).
    """
    candidates = np.asarray(candidates, dtype=int).reshape(-1, 2)
    labeled = np.asarray(labeled, dtype=int).reshape(-1, 2)
    if labeled.shape[0] == 0:
        return np.full(candidates.shape[0], np.inf)
    return pair_distance_matrix(D, candidates, labeled).min(axis=1)


def intra_pair_distance(D: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """d(P) = d(T1, T2) of each pair (n, 2), shape (n,)."""
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    return D[pairs[:, 0], pairs[:, 1]]


def uncertainty(z: npt.ArrayLike) -> np.ndarray:
    """U(P) = 0.5 - |P_pi(T1, T2) - 0.5| (eq:uncertainty) from z = sigma(T2) - sigma(T1).

    Computed as expit(-|z|), the same number without the cancellation that makes the literal
    form exactly 0 once |z| > ~37 (then every such pair ties at U = 0 whatever its diversity).
    """
    return expit(-np.abs(np.asarray(z, dtype=float)))


def log_uncertainty(z: npt.ArrayLike) -> np.ndarray:
    """log U(P) = log expit(-|z|), finite for every finite z."""
    return log_expit(-np.abs(np.asarray(z, dtype=float)))


def combine_diversity(Dp: np.ndarray, d: np.ndarray, variant: str = "Dp+d") -> np.ndarray:
    """D^k(P) of eq:acquisition from D_p^k and d(P): one of `DIVERSITY_VARIANTS`."""
    Dp = np.asarray(Dp, dtype=float)
    d = np.asarray(d, dtype=float)
    if variant == "Dp+d":
        return Dp + d
    if variant == "Dp":
        return Dp
    if variant == "d":
        return d
    if variant == "Dp*d":
        return Dp * d
    if variant == "1":
        return np.ones(np.broadcast_shapes(Dp.shape, d.shape))
    raise ValueError(f"unknown diversity variant {variant!r}; choose from {DIVERSITY_VARIANTS}")


def acquisition(
    z: npt.ArrayLike, Dp: np.ndarray, d: np.ndarray, variant: str = "Dp+d"
) -> np.ndarray:
    """log a(P) = log U(P) + log D^k(P) (eq:acquisition), from z = sigma(T2) - sigma(T1).

    The log keeps the ordering of U * D^k while U itself would underflow (U ~ e^-|z|); a pair
    with D^k = 0 gets -inf.
    """
    with np.errstate(divide="ignore"):
        return log_uncertainty(z) + np.log(combine_diversity(Dp, d, variant))
