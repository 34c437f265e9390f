"""Conversion between the plant's NumPy state and prefmpc_msgs messages (the one place for it)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time

from prefmpc_msgs.msg import Episode, PlantState
from prefmpc_plant.episode import EpisodeRunner


def time_message(seconds: float, msg: Time | None = None) -> Time:
    """A builtin_interfaces/Time for a non-negative time in seconds, rounded to the nanosecond;
    written into ``msg`` when given."""
    sec, nanosec = divmod(round(seconds * 1e9), 1_000_000_000)
    if msg is None:
        return Time(sec=sec, nanosec=nanosec)
    msg.sec = sec
    msg.nanosec = nanosec
    return msg


def duration_message(seconds: float) -> Duration:
    """A builtin_interfaces/Duration for a non-negative duration in seconds."""
    nanoseconds = round(seconds * 1e9)
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def state_message(runner: EpisodeRunner, stamp: Time, msg: PlantState | None = None) -> PlantState:
    """The current state of the runner's episode; written into ``msg`` when given (a publisher
    copies a message when it publishes, so one object can carry every tick)."""
    if msg is None:
        msg = PlantState()
    msg.episode_id = runner.episode_id
    msg.step = runner.step
    msg.horizon = runner.horizon
    msg.header.stamp = stamp
    x = runner.x
    msg.x = x.tolist()
    msg.y = runner.plant.output(x).tolist()
    return msg


def episode_message(runner: EpisodeRunner, stamp: Time) -> Episode:
    """The record of the runner's episode so far (complete once the episode is done)."""
    msg = Episode(
        episode_id=runner.episode_id,
        purpose=runner.purpose,
        nx=runner.plant.nx,
        nu=runner.plant.nu,
        steps=runner.step,
        missed_controls=runner.missed,
    )
    msg.header.stamp = stamp
    msg.x = runner.states[: runner.step + 1].ravel().tolist()
    msg.u = runner.inputs[: runner.step].ravel().tolist()
    msg.theta_versions = runner.versions[: runner.step].tolist()
    return msg


def vector(values) -> np.ndarray:
    """A float64[] field (array.array in rclpy) as a NumPy vector."""
    return np.asarray(values, dtype=float)
