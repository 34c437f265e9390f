"""Helpers for tests that use real rclpy: spinning until a condition, and messages with values."""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from rclpy.executors import Executor

MESSAGE_TYPES = (
    "PlantState",
    "Episode",
    "Control",
    "ObjectiveParams",
    "Trajectory",
    "PendingQuery",
    "PendingSet",
    "LearnerStatus",
    "LearnerProgress",
    "LabellerDescription",
)
SERVICE_TYPES = ("Compare", "Answer", "ResetEpisode", "Withdraw")


@contextmanager
def owned(executor: Executor) -> Iterator[Executor]:
    """Yield `executor`; afterwards destroy every node added to it and shut it down."""
    try:
        yield executor
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def spin_until(executor: Executor, done: Callable[[], bool], timeout: float = 20.0) -> None:
    """Spin `executor` until `done()` holds; fail the test after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        executor.spin_once(timeout_sec=0.02)


def fill(msg: Any, seed: int = 0) -> Any:
    """Give every field of a ROS message a distinct, non-default value (recursively)."""
    rng = np.random.default_rng(seed)
    for index, (name, kind) in enumerate(msg.get_fields_and_field_types().items()):
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            fill(value, seed + index + 1)
        elif kind.startswith("sequence<double") or kind.startswith("double["):
            setattr(msg, name, rng.normal(size=index + 2).tolist())
        elif kind in ("double", "float"):
            setattr(msg, name, float(rng.normal()))
        elif kind == "string":
            setattr(msg, name, f"{name}-{seed}-é")  # non-ASCII: checks UTF-8 end to end
        elif kind == "boolean":
            setattr(msg, name, True)
        elif kind in ("uint8", "octet"):
            setattr(msg, name, (seed + index) % 4)
        elif kind.startswith(("int", "uint")):
            setattr(msg, name, 1 + seed * 31 + index)
        elif kind.startswith("sequence<") and "/" in kind and "," not in kind:  # of messages
            package, _, type_name = kind[len("sequence<") : -1].partition("/")
            item = getattr(importlib.import_module(f"{package}.msg"), type_name)
            setattr(msg, name, [fill(item(), seed + index + k + 1) for k in range(2)])
        elif kind.startswith("sequence<"):
            continue  # bounded sequences of messages (service events) are filled by the test
        else:
            raise TypeError(f"fill: no rule for field {name} of type {kind}")
    return msg


def to_rosbags(msg: Any, typename: str, store: Any) -> Any:
    """The rosbags object holding the same values as an rclpy message, built field by field."""
    fielddefs = store.fielddefs[typename][1]
    values = {}
    for name, (node, detail) in fielddefs:
        value = getattr(msg, name)
        if node.name == "NAME":
            values[name] = to_rosbags(value, detail, store)
        elif node.name in ("SEQUENCE", "ARRAY"):
            (inner_node, inner), _ = detail
            if inner_node.name == "NAME":
                values[name] = [to_rosbags(v, inner, store) for v in value]
            elif inner[0] == "string":
                values[name] = list(value)
            else:
                values[name] = np.asarray(value, dtype=_numpy_dtype(inner[0]))
        else:
            values[name] = value
    return store.types[typename](**values)


def _numpy_dtype(ros_type: str) -> str:
    return {"float64": "float64", "float32": "float32", "uint8": "uint8", "char": "uint8"}.get(
        ros_type, ros_type
    )
