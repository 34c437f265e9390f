"""The base class of every prefmpc node, and its parameter declarations.

`GraphNode` is rclpy's Node without per-entity QoS-event handlers. rclpy gives every publisher
and subscription two by default; they only log an incompatible QoS or type, but each is a
Python waitable that the executor puts into its wait set again on every wait: on the
one-process graph (about 60 publishers and subscriptions) they took about a third of the
lockstep tick rate (`bench/bench_graph.py`). The QoS of every prefmpc topic is fixed in
`prefmpc_common.qos`, and the other end of a mismatch (`ros2 topic echo`, an rclcpp node) still
reports it with its own handler. A caller that wants handlers passes ``event_callbacks``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, TypeVar, cast

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter

from prefmpc_common.config import Setting, build

T = TypeVar("T")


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

    def parameter_values(self) -> dict[str, Any]:
        """Every parameter of this node and its value, as JSON takes it (the configuration the
        node used: its parameters are read-only, read once at start)."""
        # rclpy annotates the result as parameter values; it holds Parameter objects.
        parameters = cast("dict[str, Parameter]", self.get_parameters_by_prefix(""))
        return {
            name: plain_value(parameter.value) for name, parameter in sorted(parameters.items())
        }

    def declare(self, name: str, default: Any, description: str) -> Any:
        """Declare a read-only parameter (the nodes read their parameters once, at start)."""
        descriptor = ParameterDescriptor(description=description, read_only=True)
        return self.declare_parameter(name, default, descriptor).value

    def declare_config(self, schema: Iterable[Setting]) -> dict[str, Any]:
        """Declare every setting of a configuration dataclass as a read-only parameter; their
        values by name (build the dataclass with `prefmpc_common.config.build`)."""
        return {s.name: self.declare(s.name, s.default, s.description) for s in schema}

    def declare_dataclass(self, cls: type[T], schema: Iterable[Setting], **fixed: Any) -> T:
        """The configuration dataclass `cls` from its settings declared as parameters."""
        return build(cls, schema, self.declare_config(schema), **fixed)


def plain_value(value: Any) -> Any:
    """A parameter value with its arrays (array.array, tuples) as lists."""
    return value if isinstance(value, (bool, int, float, str)) else list(value)
