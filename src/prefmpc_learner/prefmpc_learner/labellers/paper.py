"""The paper's preference function Pi_kappa (eq:results:complex:prefFunc): the default labeller.

The run whose outputs settle first (kappa_eps: ||y||_2 <= eps from then on) wins; on equal
settling times the smaller max_i ||u_i||_inf wins, and an exact tie goes to the first run.
Score: kappa (steps; one JND is one step), tie-break: max |u|. Its noisy teachers are the
person models of every scored taste (`noise`); with ``beta``, ``flip_prob`` and ``tie_band``
its answers are those of the project's first oracle, draw for draw.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import read_options
from prefmpc_learner.labellers.protocol import Band, LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste
from prefmpc_learner.metrics import EPS, max_abs_u, settling_time
from prefmpc_learner.trajectory import Trajectory

__all__ = ["PreferenceFunction", "make", "prefer", "preference_from_scores"]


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


class PreferenceFunction(ScoredTaste):
    """Pi(T, S) of the paper (eq:prefFunc), exact by default, with optional noisy teachers:
    ``tie_band`` (settling times this many steps apart count as equal: max |u| decides),
    ``beta`` (Bradley-Terry rationality per step), ``near_tie`` and ``flip_prob`` (`noise`).
    Every random draw uses ``rng`` (a numpy Generator), required when any noise is on."""

    name = "paper"
    summary = (
        "the paper's rule: the first to settle (||y||_2 <= eps) wins, then the smaller max |u|"
    )
    exact_tie = "first"

    def __init__(
        self,
        C: npt.ArrayLike,
        eps: float = EPS,
        *,
        beta: float | None = None,
        flip_prob: float = 0.0,
        tie_band: float = 0.0,
        near_tie: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        noise = Noise(beta=beta, tie_band=tie_band, near_tie=near_tie, flip_prob=flip_prob)
        super().__init__(noise, rng)
        self.C = np.asarray(C, dtype=float)
        self.eps = float(eps)

    def keys(self, trajs: Sequence[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
        """(kappa, max |u|) of runs, by the metrics the experiment's scorer uses."""
        kappa = np.atleast_1d(settling_time(list(trajs), self.C, self.eps))
        return kappa.astype(float), np.atleast_1d(max_abs_u(list(trajs))).astype(float)

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(settling_time(x @ self.C.T, None, self.eps), dtype=float)

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.abs(u).max(axis=(-2, -1))

    def compare_scores(
        self,
        kappa_T: npt.ArrayLike,
        umax_T: npt.ArrayLike,
        kappa_S: npt.ArrayLike,
        umax_S: npt.ArrayLike,
    ) -> np.ndarray:
        """Labels from precomputed (kappa, max |u|) of both runs, arrays of one shape."""
        kT, kS = np.asarray(kappa_T, dtype=float), np.asarray(kappa_S, dtype=float)
        uT, uS = np.broadcast_arrays(np.asarray(umax_T, float), np.asarray(umax_S, float))
        return self.compare_keys(
            kT, np.broadcast_to(uT, kT.shape), kS, np.broadcast_to(uS, kS.shape)
        )

    def options(self) -> dict[str, float]:
        return {"eps": self.eps}

    def band(self) -> Band:
        return {"kind": "norm", "eps": self.eps, "caption": f"||y||_2 <= {self.eps:g}"}


def make(context: LabellerContext) -> PreferenceFunction:
    """The paper's rule on the context's plant and eps; options: the person model's."""
    _, noise = read_options(context, PreferenceFunction.name, {})
    return PreferenceFunction(
        context.plant.C,
        context.eps,
        beta=noise.beta,
        flip_prob=noise.flip_prob,
        tie_band=noise.tie_band,
        near_tie=noise.near_tie,
        rng=context.rng,
    )
