"""Conversion between the MPC's NumPy objects and prefmpc_msgs messages (the one place for it)."""

from __future__ import annotations

import numpy as np

from prefmpc_mpc.mpc import MPCSolution
from prefmpc_mpc.theta import Theta
from prefmpc_msgs.msg import Control, ObjectiveParams, PlantState

# OSQP's status strings that leave a usable but not fully converged solution.
_INACCURATE = ("solved inaccurate",)
_MAX_ITER = ("maximum iterations reached", "run time limit reached")


def theta_from_message(msg: ObjectiveParams) -> Theta:
    """The Theta a message holds, validated; InvalidThetaError says what is wrong."""
    nx, nu = int(msg.nx), int(msg.nu)
    return Theta.from_flat(nx, nu, msg.q, msg.r, msg.p).validate(nx, nu)


def theta_message(
    theta: Theta,
    version: int,
    *,
    strategy: str = "manual",
    iteration: int = -1,
    controller: str = "",
) -> ObjectiveParams:
    """An ObjectiveParams message for `theta` (row-major float64 matrices)."""
    q, r, p = theta.to_flat()
    return ObjectiveParams(
        version=version,
        nx=theta.nx,
        nu=theta.nu,
        q=q.tolist(),
        r=r.tolist(),
        p=p.tolist(),
        strategy=strategy,
        iteration=iteration,
        controller=controller,
    )


def solver_status(solution: MPCSolution) -> int:
    """The Control.STATUS_* code of one MPC solution."""
    if solution.status.endswith("(fallback)"):
        return Control.STATUS_FAILED
    if solution.optimal:
        return Control.STATUS_SOLVED
    if solution.status in _MAX_ITER:
        return Control.STATUS_MAX_ITER
    if solution.status in _INACCURATE:
        return Control.STATUS_INACCURATE
    return Control.STATUS_FAILED


def control_message(
    state: PlantState, u: np.ndarray, version: int, msg: Control | None = None
) -> Control:
    """The Control answering `state`, before the solver fields are filled in; written into
    ``msg`` when given (then every solver field must be set again)."""
    if msg is None:
        msg = Control()
    msg.header = state.header
    msg.episode_id = state.episode_id
    msg.step = state.step
    msg.theta_version = version
    msg.u = u.tolist()
    return msg
