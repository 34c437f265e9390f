"""Selection rules of the AL strategies: random, pool-based (alg:poolAL), query synthesis.

Also the random diagonal MPC weights of the initial controller pool C^0.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.special import expit, xlogy

from prefmpc_learner.distances import acquisition, intra_pair_distance, pair_distance_matrix
from prefmpc_mpc.theta import Theta

__all__ = [
    "AL_STRATEGIES",
    "PEER_STRATEGIES",
    "STRATEGIES",
    "bald",
    "farthest_point",
    "label_entropy",
    "random_diagonal_theta",
    "select_pool",
    "select_random",
]

AL_STRATEGIES = ("random", "pool", "qs", "full")
"""The strategies of `prefmpc_learner.al_loop.ALLoop`: random sampling, pool-based AL,
query-synthesis AL, all labels ("full")."""
PEER_STRATEGIES = ("glisp", "prefbo")
"""The peers, which learn no objective (`prefmpc_learner.peer_loops`): GLISp and
preference-based Bayesian optimization."""
STRATEGIES = AL_STRATEGIES + PEER_STRATEGIES
"""Every strategy name. A loop's generator is its position here (`split_generators`), so new
names go at the end: the earlier strategies keep their streams."""


def random_diagonal_theta(
    nx: int, nu: int, rng: np.random.Generator, log10_range: tuple[float, float] = (-2.0, 2.0)
) -> Theta:
    """Random diagonal (Q, R, P) for C^0: every diagonal entry is 10^U(log10_range), i.i.d.

    Log-uniform over a few decades (default 1e-2..1e2) spreads the closed-loop behaviors from
    sluggish to aggressive, and keeps R > 0 as the MPC needs. Draw order: q, r, p.
    """
    lo, hi = log10_range
    q, r, p = (10.0 ** rng.uniform(lo, hi, size=n) for n in (nx, nu, nx))
    return Theta.diagonal(q, r, p)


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
        variant: D^k choice, see `prefmpc_learner.distances.DIVERSITY_VARIANTS`.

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


def label_entropy(Z: np.ndarray) -> np.ndarray:
    """H(expit(z)) = softplus(z) - z expit(z), elementwise: a label's entropy from its logit,
    without log(0) at any |z|."""
    return np.logaddexp(0.0, Z) - Z * expit(Z)


def bald(Z: np.ndarray) -> np.ndarray:
    """Expected information gain of each candidate's label about theta (BALD, Houlsby et al.
    2011): H(mean_e p_e) - mean_e H(p_e), with p_e = expit(z_e) under posterior sample e.

    ``Z`` (E, nc): z = sigma(T2) - sigma(T1) of every candidate under every sample. Entropies
    are taken from z directly (stable for any |z|). Returns (nc,) values in [0, log 2].
    """
    Z = np.asarray(Z, dtype=float)
    mean_p = expit(Z).mean(axis=0)
    h_each = label_entropy(Z).mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h_mean = -(xlogy(mean_p, mean_p) + xlogy(1.0 - mean_p, 1.0 - mean_p))
    return np.maximum(h_mean - h_each, 0.0)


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
