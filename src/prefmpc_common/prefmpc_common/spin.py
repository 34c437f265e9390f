"""The `main` of every prefmpc node executable, as in ros2/examples: init, spin, clean exit."""

from __future__ import annotations

import signal
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Spin the node `make_node()` until Ctrl-C (exit 0) or an external shutdown (exit 1)."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    except ExternalShutdownException:
        return 1
    finally:
        quiet_cleanup()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def quiet_cleanup() -> None:
    """Ignore further Ctrl-C from here on: `ros2 launch` sends its SIGINT after the terminal's,
    and one arriving in `destroy_node` would end the cleanup with a KeyboardInterrupt
    traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
