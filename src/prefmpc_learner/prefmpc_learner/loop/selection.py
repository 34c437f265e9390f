"""Selection rules of the AL strategies: random sampling, the pool-based top pairs
(alg:poolAL) and query synthesis's farthest state (eq:greedy_dist)."""

from __future__ import annotations

import itertools

import numpy as np

from prefmpc_learner.loop.distances import acquisition, intra_pair_distance, pair_distance_matrix

__all__ = ["farthest_point", "select_pool", "select_random"]


def select_random(n_candidates: int, n_k: int, rng: np.random.Generator) -> np.ndarray:
    """Random sampling: ``n_k`` distinct candidate indices drawn uniformly."""
    return rng.choice(n_candidates, size=min(n_k, n_candidates), replace=False)


def select_pool(
    z: np.ndarray,
    D: np.ndarray,
    candidates: np.ndarray,
    labeled: np.ndarray,
    n_k: int = 1,
    variant: str = "Dp+d",
) -> np.ndarray:
    """Pool-based selection (alg:poolAL): top ``n_k`` candidates by a = U * D^k (eq:acquisition).

    Args:
        z: sigma(T2) - sigma(T1) of each candidate under the current surrogate, shape (nc,)
            (P_pi(T1, T2) = expit(z), eq:prob).
        D: matrix of d (eq:euclidean_traj_dist) between trajectories; pairs index its rows.
        candidates: (nc, 2) trajectory rows of the unlabeled pairs.
        labeled: (nl, 2) trajectory rows of the labeled pairs (nl >= 1).
        n_k: batch size.
        variant: D^k choice, see `prefmpc_learner.loop.distances.DIVERSITY_VARIANTS`.

    Greedy batch: after each pick, the picked pair joins the labeled set for D_p^k of the next
    pick (diversity inside a batch). For n_k = 1 this is exactly the top acquisition. Ties go
    to the lowest index (``argmax``). Returns indices into ``candidates``, in picking order.
    """
    candidates = np.asarray(candidates, dtype=int).reshape(-1, 2)
    labeled = np.asarray(labeled, dtype=int).reshape(-1, 2)
    if labeled.shape[0] == 0:
        raise ValueError("pool-based selection needs a non-empty labeled set")
    Dp = pair_distance_matrix(D, candidates, labeled).min(axis=1)
    d = intra_pair_distance(D, candidates)
    available = np.ones(candidates.shape[0], dtype=bool)
    picked: list[int] = []
    for _ in range(min(n_k, candidates.shape[0])):
        a = acquisition(z, Dp, d, variant)
        free = np.flatnonzero(available)
        i = int(free[np.argmax(a[free])])
        picked.append(i)
        available[i] = False
        Dp = np.minimum(Dp, pair_distance_matrix(D, candidates, candidates[i : i + 1])[:, 0])
    return np.array(picked, dtype=int)


def farthest_point(
    existing: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    n_candidates: int = 4096,
) -> np.ndarray:
    """Greedy farthest point x_0^k = argmax_{x in X0} min_l ||x - x_{0,l}||^2 (eq:greedy_dist).

    X0 is the box [lower, upper]. The argmax is taken exactly over a finite candidate set: the
    2^nx box corners (for nx <= 12) followed by ``n_candidates`` uniform samples from ``rng``;
    ties go to the first candidate. With no existing states the first corner is returned.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    nx = lower.size
    parts = []
    if nx <= 12:
        parts.append(np.array(list(itertools.product((0.0, 1.0), repeat=nx))))
    parts.append(rng.random((n_candidates, nx)))
    cand = lower + np.concatenate(parts) * (upper - lower)
    existing = np.asarray(existing, dtype=float).reshape(-1, nx)
    if existing.shape[0] == 0:
        return cand[0]
    d2 = ((cand[:, None, :] - existing[None, :, :]) ** 2).sum(-1).min(axis=1)
    return cand[int(np.argmax(d2))]
