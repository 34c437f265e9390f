"""The rule by which a theta is scored on fixed states: the experiment's final controllers, its
best C^0 and the oracle studies (`pool_bound`, `search_ceiling`) all use it, so their blocks
pair in `experiment_compare`."""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.metrics import max_abs_u, settling_time
from prefmpc_learner.trajectory import simulate_batch
from prefmpc_mpc.theta import Theta

__all__ = ["Scorer", "metrics_block"]


class Scorer:
    """Settling times and max |u| of a theta's closed loops (the batched exact MPC) from fixed
    initial states; ``fallbacks`` counts the members the batch re-simulated per step."""

    def __init__(self, plant: Any, horizon: int, n_steps: int, C: np.ndarray, eps: float):
        self.plant, self.horizon, self.n_steps, self.C, self.eps = plant, horizon, n_steps, C, eps
        self.fallbacks = 0

    def __call__(self, theta: Theta, x0s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        batch = simulate_batch(self.plant, theta, x0s, self.n_steps, horizon=self.horizon)
        self.fallbacks += batch.n_fallback
        trajs = batch.trajectories
        kappa = np.atleast_1d(settling_time(trajs, self.C, self.eps)).astype(int)
        return kappa, np.atleast_1d(max_abs_u(trajs)).astype(float)


def metrics_block(kappa: np.ndarray, umax: np.ndarray, n_steps: int) -> dict[str, Any]:
    """A results.json block ("eval" or "test") of settling times ``kappa`` and max |u|."""
    return {
        "mean_settling": float(np.mean(kappa)),
        "max_settling": int(np.max(kappa)),
        "unsettled": int(np.sum(kappa >= n_steps)),
        "mean_max_u": float(np.mean(umax)),
        "settling": kappa.tolist(),
        "max_u": umax.tolist(),
    }
