"""Claim a ROS 2 domain of one's own on this machine: for tests, benchmarks and private runs.

A process that sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a domain id that no other process
on the machine holds can never exchange messages with another graph, however many run at once.
The id is reserved by ROS's own `domain_coordinator` (a port bound per id) for the process's
lifetime. Call it before anything creates a rclpy Context; subprocesses inherit the environment,
hence the domain.
"""

from __future__ import annotations

import contextlib
import os

from domain_coordinator import domain_id

_held = contextlib.ExitStack()  # the reservations, kept until the process exits


def claim_domain_id() -> int:
    """Reserve a domain id (1-100) that no other process on the machine holds; return it."""
    return _held.enter_context(domain_id())


def isolate() -> int:
    """Put this process (and its children) on a private localhost-only domain; returns its id."""
    domain = claim_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return domain
