"""Conversion between learner objects and prefmpc_msgs messages (the one place for it)."""

from __future__ import annotations

import numpy as np

from prefmpc_learner.trajectory import Trajectory
from prefmpc_msgs.msg import LabellerDescription
from prefmpc_msgs.msg import Trajectory as TrajectoryMsg
from prefmpc_plant.episode import MAX_STEPS


class MalformedMessageError(ValueError):
    """A message whose content cannot be used; the text says why."""


def trajectory_message(traj: Trajectory, episode_id: int = 0) -> TrajectoryMsg:
    """A Trajectory message (row-major x and u) for a core trajectory."""
    n_steps, nu = traj.u.shape
    return TrajectoryMsg(
        nx=traj.x.shape[1],
        nu=nu,
        steps=n_steps,
        x=traj.x.ravel().tolist(),
        u=traj.u.ravel().tolist(),
        x0=traj.x0.tolist(),
        controller=traj.controller,
        theta_version=traj.theta_version,
        episode_id=episode_id,
    )


def trajectory_from_message(msg: TrajectoryMsg) -> Trajectory:
    """The core trajectory a message holds; MalformedMessageError if sizes or values are bad."""
    nx, nu, steps = int(msg.nx), int(msg.nu), int(msg.steps)
    if nx < 1 or nu < 1 or steps < 1:
        raise MalformedMessageError(f"nx, nu and steps must be >= 1, got {nx}, {nu}, {steps}")
    if steps > MAX_STEPS:
        raise MalformedMessageError(f"steps must be <= {MAX_STEPS} (an episode), got {steps}")
    for name, values, size in (
        ("x", msg.x, (steps + 1) * nx),
        ("u", msg.u, steps * nu),
        ("x0", msg.x0, nx),
    ):
        if len(values) != size:
            raise MalformedMessageError(
                f"{name} has {len(values)} values; nx={nx}, nu={nu}, steps={steps} need {size}"
            )
    x = np.asarray(msg.x, dtype=float).reshape(steps + 1, nx)
    u = np.asarray(msg.u, dtype=float).reshape(steps, nu)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise MalformedMessageError("x or u has non-finite values")
    if not np.array_equal(x[0], np.asarray(msg.x0, dtype=float)):
        raise MalformedMessageError("x0 differs from the first row of x")
    return Trajectory(x=x, u=u, controller=msg.controller, theta_version=int(msg.theta_version))


def description_message(described: dict) -> LabellerDescription:
    """The /prefmpc/labeller message of a Labeller's ``describe()`` (no band: ``band_kind``
    "")."""
    band = described.get("band")
    return LabellerDescription(
        name=str(described["name"]),
        summary=str(described.get("summary", "")),
        band_kind="" if band is None else str(band["kind"]),
        band_eps=0.0 if band is None else float(band["eps"]),
        band_caption="" if band is None else str(band["caption"]),
    )
