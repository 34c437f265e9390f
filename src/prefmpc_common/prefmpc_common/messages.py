"""Conversions that every node's messages need: times, durations and float64[] fields."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time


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


def vector(values) -> np.ndarray:
    """A float64[] field (array.array in rclpy) as a NumPy vector."""
    return np.asarray(values, dtype=float)
