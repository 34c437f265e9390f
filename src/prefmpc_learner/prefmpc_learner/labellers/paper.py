"""Preference function Pi_kappa of the paper (eq:results:complex:prefFunc) and noisy teachers."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from prefmpc_learner.metrics import EPS, max_abs_u, settling_time
from prefmpc_learner.trajectory import Trajectory

__all__ = ["PreferenceFunction", "prefer", "preference_from_scores"]


def preference_from_scores(kappa_T, umax_T, kappa_S, umax_S):
    """Pi_kappa from precomputed scores (eq:results:complex:prefFunc), elementwise.

    1 if kappa(T) < kappa(S); 0 if kappa(T) > kappa(S); on equal settling times the tie-break
    Pi_u: 1 if max||u(T)||_inf <= max||u(S)||_inf else 0 (so an exact tie prefers T).
    Returns an int for scalars, an int array otherwise.
    """
    kT, kS = np.asarray(kappa_T), np.asarray(kappa_S)
    p = np.where(kT == kS, np.asarray(umax_T) <= np.asarray(umax_S), kT < kS).astype(int)
    return int(p) if p.ndim == 0 else p


def prefer(T: Trajectory, S: Trajectory, C: npt.ArrayLike, eps: float = EPS) -> int:
    """Pi_kappa(T, S) (eq:results:complex:prefFunc): 1 if T is preferred to S, else 0.

    ``C`` is the output matrix used by the settling time (y = C x).
    """
    return preference_from_scores(
        settling_time(T, C, eps), max_abs_u(T), settling_time(S, C, eps), max_abs_u(S)
    )


class PreferenceFunction:
    """Preference oracle Pi(T, S) -> {0, 1} for nodes and experiments (eq:prefFunc).

    Default: the paper's deterministic Pi_kappa. Optional noisy teachers (all off by default),
    applied in this order, with dk = kappa(S) - kappa(T) (> 0 means T settles faster):

    1. ``tie_band``: if |dk| <= tie_band the settling times count as equal and the tie-break
       Pi_u decides (deterministically);
    2. ``beta`` (Bradley-Terry rationality): otherwise P(label = 1) = sigmoid(beta * dk)
       instead of the hard decision (beta -> inf recovers Pi_kappa);
    3. ``flip_prob``: the label is finally flipped with this probability.

    Every random draw uses ``rng`` (a numpy Generator), required when any noise is on.
    """

    def __init__(
        self,
        C: npt.ArrayLike,
        eps: float = EPS,
        *,
        beta: float | None = None,
        flip_prob: float = 0.0,
        tie_band: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.C = np.asarray(C, dtype=float)
        self.eps = float(eps)
        self.beta = beta
        self.flip_prob = float(flip_prob)
        self.tie_band = float(tie_band)
        if not 0.0 <= self.flip_prob <= 1.0 or self.tie_band < 0.0:
            raise ValueError("flip_prob must be in [0, 1] and tie_band >= 0")
        if (beta is not None or self.flip_prob > 0.0) and rng is None:
            raise ValueError("a noisy teacher needs an explicit numpy Generator rng")
        self.rng = rng

    @property
    def noisy(self) -> bool:
        """True if labels are random (Bradley-Terry or flips)."""
        return self.beta is not None or self.flip_prob > 0.0

    def scores(self, traj: Trajectory) -> tuple[int, float]:
        """(kappa_eps, max||u||_inf) of one trajectory."""
        return settling_time(traj, self.C, self.eps), max_abs_u(traj)

    def compare_scores(self, kappa_T, umax_T, kappa_S, umax_S):
        """Label(s) from precomputed scores; vectorized over arrays of equal shape."""
        kT = np.asarray(kappa_T, dtype=float)
        kS = np.asarray(kappa_S, dtype=float)
        dk = kS - kT
        tie = np.abs(dk) <= self.tie_band
        by_u = np.asarray(umax_T) <= np.asarray(umax_S)
        if self.beta is None:
            by_kappa = dk > 0
        else:
            assert self.rng is not None  # checked in __init__: noise needs an rng
            p1 = 1.0 / (1.0 + np.exp(-self.beta * dk))
            by_kappa = self.rng.random(dk.shape) < p1
        p = np.where(tie, by_u, by_kappa)
        if self.flip_prob > 0.0:
            assert self.rng is not None  # checked in __init__: noise needs an rng
            p = np.logical_xor(p, self.rng.random(dk.shape) < self.flip_prob)
        p = p.astype(int)
        return int(p) if p.ndim == 0 else p

    def compare(self, T: Trajectory, S: Trajectory) -> int:
        """Pi(T, S): 1 if T is preferred to S, else 0."""
        return self.compare_scores(*self.scores(T), *self.scores(S))

    __call__ = compare
