"""Batched measures of runs that several tastes read: outputs, settling, peaks, overshoot.

Every function takes arrays with the runs first: states x (B, N+1, nx), inputs u (B, N, nu),
outputs y (B, N+1, ny); the time axis is the second.
"""

from __future__ import annotations

import numpy as np

__all__ = ["first_settled", "outputs", "overshoot", "per_output_settling", "quadratic"]


def outputs(x: np.ndarray, C: np.ndarray) -> np.ndarray:
    """y_t = C x_t, shape (B, N+1, ny)."""
    return x @ np.asarray(C, dtype=float).T


def first_settled(ok: np.ndarray) -> np.ndarray:
    """The paper's settling rule on a condition ``ok`` (..., N+1): the first step from which
    ``ok`` holds to the end, N if it does not hold at N (as metrics.settling_time)."""
    n = ok.shape[-1] - 1
    tail = np.flip(np.logical_and.accumulate(np.flip(ok, -1), axis=-1), -1)
    return np.minimum(n + 1 - tail.sum(axis=-1), n)


def per_output_settling(y: np.ndarray, eps: float) -> np.ndarray:
    """Settling time of each output by |y_j| <= eps, shape (B, ny)."""
    return first_settled(np.moveaxis(np.abs(y) <= eps, -1, -2))


def overshoot(y: np.ndarray, eps: float) -> np.ndarray:
    """How far each output goes past the target (0) on the far side of where it started,
    (B, ny): max_t -sign(y_j,0) y_j,t, clipped at 0; an output that starts within ``eps`` of the
    target has no side, and its largest |y_j,t| counts."""
    y0 = y[:, :1, :]
    side = np.where(np.abs(y0) > eps, np.sign(y0), 0.0)
    past = np.where(side != 0.0, -side * y, np.abs(y))
    return np.maximum(past.max(axis=1), 0.0)


def quadratic(v: np.ndarray, W: np.ndarray) -> np.ndarray:
    """sum_t v_t' W v_t of sequences v (B, T, n), shape (B,)."""
    return np.einsum("bti,ij,btj->b", v, W, v, optimize=True)
