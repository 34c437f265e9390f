"""The base class of every prefmpc node: rclpy's Node without per-entity QoS-event handlers.

rclpy gives every publisher and subscription two event handlers by default; they only log an
incompatible QoS or an incompatible type. Each one is a Python waitable that the executor puts
into its wait set again on every wait, so on the one-process graph (about 60 publishers and
subscriptions) they took about a third of the lockstep tick rate (`bench/bench_graph.py`). The
QoS of every prefmpc topic is fixed in `prefmpc_plant.graph`, and the other end of a mismatch
(`ros2 topic echo`, an rclcpp node, a foreign rclpy node) still reports it with its own default
handler. A caller that wants handlers passes ``event_callbacks`` explicitly.
"""

from __future__ import annotations

from typing import Any

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node


class GraphNode(Node):
    """A Node whose publishers and subscriptions (its own, `/parameter_events`, the time
    source's `/clock`) get no default QoS-event handlers."""

    def create_publisher(self, *args: Any, event_callbacks=None, **kwargs: Any):
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(*args, event_callbacks=event_callbacks, **kwargs)

    def create_subscription(self, *args: Any, event_callbacks=None, **kwargs: Any):
        if event_callbacks is None:
            event_callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(*args, event_callbacks=event_callbacks, **kwargs)
