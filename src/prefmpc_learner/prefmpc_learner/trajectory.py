"""Closed-loop trajectories: the `Trajectory` record, `simulate` (one closed loop, any
controller) and `simulate_batch` (many closed loops of one theta, the batched exact MPC)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the batch (and OSQP, for its fallback) loads with simulate_batch only
    from prefmpc_mpc.batch import BatchMPC, BatchRollout
    from prefmpc_mpc.theta import Theta

__all__ = ["BatchTrajectories", "Trajectory", "simulate", "simulate_batch"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One closed-loop trajectory (x_0..x_N, u_0..u_{N-1}) of the paper's space T.

    Attributes:
        x: states, shape (N+1, nx); ``x[0]`` is the initial state.
        u: inputs, shape (N, nu).
        controller: name of the state-feedback law that produced it.
        theta_version: the /mpc/theta version of the controls (the wire's convention: versions
            start at 1, 0 = none, as in a direct simulation).

    The arrays are made read-only so that a cached trajectory cannot be altered by a consumer.
    Equality is identity (``eq=False``): compare arrays explicitly if needed.
    """

    x: np.ndarray
    u: np.ndarray
    controller: str = ""
    theta_version: int = 0

    def __post_init__(self) -> None:
        x = np.array(self.x, dtype=float)
        u = np.array(self.u, dtype=float)
        if x.ndim != 2 or u.ndim != 2 or x.shape[0] != u.shape[0] + 1:
            raise ValueError(f"expected x (N+1, nx) and u (N, nu), got {x.shape} and {u.shape}")
        x.setflags(write=False)
        u.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "u", u)

    @property
    def x0(self) -> np.ndarray:
        """Initial state x_0, shape (nx,)."""
        return self.x[0]

    @property
    def n_steps(self) -> int:
        """Number of steps N (number of inputs)."""
        return self.u.shape[0]


def simulate(
    plant: Any,
    controller: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    n_steps: int = 30,
    *,
    name: str | None = None,
    theta_version: int = 0,
) -> Trajectory:
    """Run ``n_steps`` of the closed loop x_{i+1} = plant.step(x_i, controller(x_i)) from ``x0``.

    ``controller.reset()`` is called first when it exists (an MPC clears its warm start), so a
    trajectory depends only on (controller, x0). ``name`` defaults to ``controller.name`` or the
    controller's class name.
    """
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset()
    if name is None:
        name = str(getattr(controller, "name", type(controller).__name__))
    x = np.empty((n_steps + 1, plant.nx))
    u = np.empty((n_steps, plant.nu))
    x[0] = x0
    for i in range(n_steps):
        u[i] = controller(x[i])
        x[i + 1] = plant.step(x[i], u[i])
    return Trajectory(x=x, u=u, controller=name, theta_version=theta_version)


@dataclass(frozen=True, eq=False)
class BatchTrajectories:
    """Trajectories of :func:`simulate_batch`, in the order of its initial states; iterates and
    indexes like the list ``trajectories``.

    Attributes:
        trajectories: one `Trajectory` per initial state.
        fallback: (B,) bool, the member was simulated by the per-step MPC (OSQP + active-set
            polish) because the batch could not certify one of its ticks.
        rollout: the `prefmpc_mpc.batch.BatchRollout` behind them (iteration statistics).
    """

    trajectories: list[Trajectory]
    fallback: np.ndarray
    rollout: BatchRollout

    @property
    def n_fallback(self) -> int:
        """Members simulated by the per-step MPC."""
        return int(np.count_nonzero(self.fallback))

    def __len__(self) -> int:
        return len(self.trajectories)

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.trajectories)

    def __getitem__(self, i: int) -> Trajectory:
        return self.trajectories[i]


def simulate_batch(
    plant: Any,
    theta: Theta,
    x0s: np.ndarray,
    n_steps: int = 30,
    *,
    horizon: int = 30,
    name: str = "",
    theta_version: int = 0,
    mpc: BatchMPC | None = None,
) -> BatchTrajectories:
    """The closed loops of the MPC with objective ``theta`` from every row of ``x0s`` (B, nx),
    ``n_steps`` each, solved together by `prefmpc_mpc.batch.BatchMPC` (one exact box QP per
    member and tick); equal to ``simulate(plant, MPC(plant, theta, horizon), x0)`` per row to
    round-off wherever both certify their QPs. Members the batch cannot certify are simulated
    by that per-step path (``fallback``). ``mpc``: a `BatchMPC` of ``theta`` and ``horizon``
    built before, whose cache of active sets then serves this call too (the trajectories do
    not depend on it).
    """
    from prefmpc_mpc.batch import BatchMPC

    if mpc is None:
        mpc = BatchMPC(plant, theta, horizon)
    rollout = mpc.rollout(x0s, n_steps)
    trajectories = [
        Trajectory(x=x, u=u, controller=name, theta_version=theta_version)
        for x, u in zip(rollout.x, rollout.u, strict=True)
    ]
    return BatchTrajectories(trajectories, rollout.fallback.copy(), rollout)
