"""The replay node: re-publishes a recording with /clock, so other nodes or Foxglove can watch it.

A thin rclpy layer over `replay.Cursor`: one steady timer publishes every message that is due
(the CDR bytes as recorded) after a /clock at that message's log time.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from prefmpc_analysis.recording import Recording
from prefmpc_analysis.replay import Cursor, schedule
from prefmpc_common.interfaces import message_class
from prefmpc_common.names import CLOCK_TOPIC
from prefmpc_common.node import GraphNode

TICK = 0.001  # s: timer period, the resolution of the replay's timing
QUEUE_DEPTH = 1000


def replay_qos(latched: bool) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QUEUE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Player(GraphNode):
    """Publishes `recording` at `rate` once `start()` is called; `done` once a pass ended."""

    def __init__(
        self,
        recording: Recording,
        rate: float = 1.0,
        topics: list[str] | None = None,
        loop: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__("prefmpc_replay", **kwargs)
        self.cursor = Cursor(schedule(recording.messages, rate, topics), loop)
        names = {due.message.topic for due in self.cursor.plan}
        self.pubs = {
            name: self.create_publisher(
                message_class(recording.topics[name].msgtype),
                name,
                replay_qos(recording.topics[name].latched),
            )
            for name in sorted(names)
        }
        self.clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, replay_qos(False))
        self.started: float | None = None
        self.timer = self.create_timer(
            TICK, self.on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    @property
    def done(self) -> bool:
        return self.cursor.finished

    def start(self) -> None:
        self.started = time.monotonic()

    def on_timer(self) -> None:
        if self.started is None:
            return
        for message in self.cursor.due(time.monotonic() - self.started):
            clock = ClockMsg()
            clock.clock.sec, clock.clock.nanosec = divmod(message.log_time, 10**9)
            self.clock_pub.publish(clock)
            self.pubs[message.topic].publish(message.data)
        if self.done:
            self.timer.cancel()
