"""Conversion between the plant's NumPy state and prefmpc_msgs messages (the one place for it)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time

from prefmpc_msgs.msg import Episode, PlantState
from prefmpc_plant.episode import EpisodeRunner


def time_message(seconds: float) -> Time:
    """A builtin_interfaces/Time for a non-negative time in seconds, rounded to the nanosecond."""
    nanoseconds = round(seconds * 1e9)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def duration_message(seconds: float) -> Duration:
    """A builtin_interfaces/Duration for a non-negative duration in seconds."""
    nanoseconds = round(seconds * 1e9)
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def state_message(runner: EpisodeRunner, stamp: Time) -> PlantState:
    """The current state of the runner's episode."""
    msg = PlantState(episode_id=runner.episode_id, step=runner.step, horizon=runner.horizon)
    msg.header.stamp = stamp
    msg.x = runner.x.tolist()
    msg.y = runner.plant.output(runner.x).tolist()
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
