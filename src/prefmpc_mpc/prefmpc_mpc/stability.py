"""Stabilizing ingredients of a learned MPC objective and the check every published theta gets.

A learned (Q, R, P) can make an MPC that never settles: a low-rank Q leaves modes of an undamped
plant unpenalized, R -> 0 makes the QP ill-posed, a collapsed P drops the terminal cost. Two
tools answer that (Rawlings, Mayne, Diehl, *Model Predictive Control*, ch. 2):

* `stabilizing_theta`: Q and R floored at a fraction of their own scale (so the rule is
  scale-free: sigma's scale only sets the sharpness of the logistic) and the terminal cost P from
  the discrete algebraic Riccati equation of (A, B, Q, R). Without active constraints the MPC
  then equals the LQR of (Q, R), stabilizing whenever Q > 0 and R > 0.
* `check_theta`: the spectral radius of A + B K, K the MPC's unconstrained first-input gain
  (the same condensed QP as `prefmpc_mpc.mpc.MPC`), below 1 means the unconstrained closed
  loop is asymptotically stable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from prefmpc_mpc.qp import condensed_qp, prediction_matrices
from prefmpc_mpc.theta import Theta

__all__ = [
    "StabilityCheck",
    "check_theta",
    "dare_terminal",
    "normalized",
    "stabilizing_theta",
    "unconstrained_gain",
]

STABLE_RADIUS = 1.0 - 1e-9
"""Largest spectral radius counted as stable (strictly inside the unit circle)."""


@dataclass(frozen=True)
class StabilityCheck:
    """Outcome of `check_theta`: ``stable`` iff ``spectral_radius`` < `STABLE_RADIUS`."""

    stable: bool
    spectral_radius: float
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "reason": self.reason,
        }


def dare_terminal(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P solving the DARE P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q (exactly symmetric)."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return 0.5 * (P + P.T)


def stabilizing_theta(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P: np.ndarray,
    *,
    floor: float = 1e-3,
    terminal: str = "dare",
) -> Theta:
    """The MPC theta of a fitted (Q, R, P): normalized, floored, with a DARE terminal cost.

    With s = (tr Q + tr R) / (nx + nu) the mean eigenvalue, Q/s + floor I and R/s + floor I
    (the same minimiser ordering of trajectories up to the floor; a fit that learned nothing
    gives identities). ``terminal="dare"``: P from `dare_terminal`; "learned": P/s.
    """
    nx, nu = np.shape(Q)[0], np.shape(R)[0]
    Q, R, P = normalized(Q, R, P) or (np.eye(nx), np.eye(nu), np.eye(nx))
    Qs = Q + floor * np.eye(Q.shape[0])
    Rs = R + floor * np.eye(R.shape[0])
    Ps = dare_terminal(A, B, Qs, Rs) if terminal == "dare" else P
    return Theta(Q=Qs, R=Rs, P=Ps)


def normalized(
    Q: np.ndarray, R: np.ndarray, P: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(Q, R, P) / s, symmetrized, with s = (tr Q + tr R) / (nx + nu) their mean eigenvalue
    (sigma's scale is only the logistic's sharpness); None for a fit that learned nothing (s
    not above the smallest normal float)."""
    Q, R, P = (0.5 * (np.asarray(M, float) + np.asarray(M, float).T) for M in (Q, R, P))
    s = (np.trace(Q) + np.trace(R)) / (Q.shape[0] + R.shape[0])
    if not (np.isfinite(s) and s > np.finfo(float).tiny):
        return None
    return Q / s, R / s, P / s


def unconstrained_gain(A: np.ndarray, B: np.ndarray, theta: Theta, horizon: int) -> np.ndarray:
    """K (nu, nx) with u_0^* = K x of the MPC eq:prefMPC without constraints."""
    N = int(horizon)
    Phi, Gamma = prediction_matrices(A, B, N)
    H2, F2 = condensed_qp(Phi, Gamma, theta, N)  # the MPC's own QP data
    return -np.linalg.solve(H2, F2)[: B.shape[1]]


def check_theta(plant: Any, theta: Theta, horizon: int) -> StabilityCheck:
    """Whether the MPC of ``theta`` (without constraints) makes the closed loop asymptotically
    stable: spectral radius of A + B K below 1."""
    A = np.asarray(plant.A, dtype=float)
    B = np.asarray(plant.B, dtype=float)
    try:
        K = unconstrained_gain(A, B, theta, horizon)
    except np.linalg.LinAlgError as exc:
        return StabilityCheck(False, float("inf"), f"the QP Hessian is singular: {exc}")
    radius = float(np.max(np.abs(np.linalg.eigvals(A + B @ K))))
    if not np.isfinite(radius):
        return StabilityCheck(False, float("inf"), "non-finite gain")
    if radius < STABLE_RADIUS:
        return StabilityCheck(True, radius, "spectral radius of A + BK below 1")
    return StabilityCheck(False, radius, f"spectral radius of A + BK is {radius:.6g} >= 1")
