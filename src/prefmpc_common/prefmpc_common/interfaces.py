"""The rclpy class of a ROS type given by name, as recordings and `ros2 topic` name types."""

from __future__ import annotations

import importlib
from typing import Any


def message_class(ros_type: str) -> Any:
    """The rclpy class of `pkg/msg/Name` or `pkg/srv/Name_{Request,Response,Event}`."""
    package, kind, name = ros_type.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    if kind == "srv":
        service, part = name.rsplit("_", 1)
        return getattr(getattr(module, service), part)
    return getattr(module, name)
