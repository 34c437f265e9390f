"""The `main` of every prefmpc node executable, as in ros2/examples: init, spin, clean exit."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Spin the node `make_node()` until Ctrl-C (exit 0) or an external shutdown (exit 1).

    rclpy's own SIGINT handler shuts the context down as well as raising KeyboardInterrupt, so
    a Ctrl-C can surface as either exception, whichever the executor meets first; a Ctrl-C is
    told apart by `interrupt_once`, so its exit is always 0.
    """
    interrupted = interrupt_once(signal.SIGINT)
    rclpy.init(args=args)
    node = None
    external = False
    try:
        try:
            node = make_node()
            rclpy.spin(node)
        except ExternalShutdownException:
            external = True
    except KeyboardInterrupt:
        pass
    except Exception:
        if not interrupted_start(interrupted):
            raise
    finally:
        quiet_cleanup()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if external and not interrupted.is_set() else 0


def interrupt_once(*signums: int) -> threading.Event:
    """Handle ``signums`` in Python (SIGINT before `rclpy.init`, which chains to it): set the
    returned event, and raise KeyboardInterrupt at the first signal only, so a burst of them
    (a terminal's Ctrl-C, then ``ros2 launch``'s SIGINT, a supervisor's SIGTERM) cannot
    interrupt the cleanup that the first one started.

    A signal that lands while Python runs a callback whose exceptions it ignores (a garbage
    collector callback, as JAX installs one) has its KeyboardInterrupt swallowed and printed as
    "Exception ignored"; the unraisable hook installed here drops that print and re-arms, so
    the next signal raises again instead of being taken for the second of a burst."""
    seen = threading.Event()

    def handler(signum: int, frame: FrameType | None) -> None:
        first = not seen.is_set()
        seen.set()
        if first:
            raise KeyboardInterrupt

    previous = sys.unraisablehook

    def unraisable(info: Any) -> None:
        if info.exc_type is KeyboardInterrupt:
            seen.clear()
            return
        previous(info)

    sys.unraisablehook = unraisable
    for signum in signums:
        signal.signal(signum, handler)
    return seen


def interrupted_start(interrupted: threading.Event) -> bool:
    """Whether a failure is a Ctrl-C's doing: the signal came (``interrupted``) and rclpy's own
    handler shut the context down, so a node still being built fails to create an entity
    (RCLError: "context is invalid") instead of seeing a KeyboardInterrupt."""
    return interrupted.is_set() and not rclpy.ok()


def quiet_cleanup() -> None:
    """Ignore further Ctrl-C from here on: `ros2 launch` sends its SIGINT after the terminal's,
    and one arriving in `destroy_node` would end the cleanup with a KeyboardInterrupt
    traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
