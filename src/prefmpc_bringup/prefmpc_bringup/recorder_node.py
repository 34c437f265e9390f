"""The recorder node: every topic of the graph and all service traffic into a rosbag2/MCAP folder.

`ros2 bag record` is not available on every machine the graph runs on, so this node does its job
for the prefmpc graph: it subscribes to the graph's topics and to the service introspection
topics (`/<service>/_service_event`) as they appear, stores the CDR bytes as received (no
deserialization), and writes them with `BagWriter`.

No executor waits on the recorded subscriptions: a steady timer drains them every
`drain_period` (0.05 s), taking every queued message of every topic, in the order of their
receive times. A callback per message would cost the one-process graph three executor
callbacks per lockstep tick (/clock, /plant/state, /mpc/control) and a dozen more entities in
the wait set it rebuilds on every wait; drained, a tick costs the recorder ~10 us per message
(`bench/bench_graph.py`). Queues are QUEUE_DEPTH deep, so a topic keeps up to 20,000 msg/s.

Times: a message's log time is its wall-clock receive time as the middleware stamped it on
arrival, its publish time the publisher's send time (as rosbag2 records them), so a bag plays
back at real speed even when the graph runs on simulated time (`use_sim_time`); the sim time of
a message is in its own header stamp.

A bag that cannot be written (a full disk, a read-only file system: an OSError in the writer's
fsync thread or in a drain or flush here) stops the recording: one error names the file and the
system's reason, the subscriptions go, and `BagWriteError` ends the spin (`main` exits
EXIT_CANNOT_WRITE, which the supervisor of `prefmpc run --processes` does not restart). What was
flushed before stays readable.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Iterator
from functools import partial
from operator import itemgetter
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from prefmpc_bringup.bag_writer import BagWriteError, BagWriter
from prefmpc_common import names
from prefmpc_common.interfaces import message_class
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import interrupt_once

# Deep enough that a lockstep burst is not dropped between two drains or while a chunk is written.
QUEUE_DEPTH = 1000
EXIT_CANNOT_WRITE = 74  # sysexits' EX_IOERR: the bag cannot be written; a restart would repeat it
STOPPED = "recording stopped: "  # the start of the recorder's one error line (the supervisor's)


def subscription_qos(publishers: list[TopicEndpointInfo]) -> QoSProfile:
    """A QoS that matches every publisher (as rosbag2 adapts it) with a deep queue.

    Transient local only when all publishers offer it, so that a late-joining recorder still
    gets latched values (/mpc/theta, /prefmpc/pending) and volatile publishers still match.
    """
    offered = [info.qos_profile for info in publishers]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QUEUE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _qos_time(duration: Duration) -> QosTime:
    return QosTime(*divmod(duration.nanoseconds, 10**9))


def offered_qos(info: TopicEndpointInfo) -> Qos:
    """A publisher's QoS as rosbags' `Qos` (the enums share rmw's names and values)."""
    q = info.qos_profile
    return Qos(
        history=QosHistory[q.history.name],
        depth=q.depth,
        reliability=QosReliability[q.reliability.name],
        durability=QosDurability[q.durability.name],
        deadline=_qos_time(q.deadline),
        lifespan=_qos_time(q.lifespan),
        liveliness=QosLiveliness[q.liveliness.name],
        liveliness_lease_duration=_qos_time(q.liveliness_lease_duration),
        avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions,
    )


class Recorder(GraphNode):
    """Records the graph's topics into the bag folder `output`; the bag is closed on destroy.

    Topics are subscribed when they appear in the graph with a publisher (their type and QoS
    come from it), so the discovery check runs at start and then every `flush_period`. The
    recorded subscriptions are hidden from executors (:attr:`subscriptions`): the drain timer
    takes their messages (:meth:`drain`), and destroying the node drains them a last time.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        output = self.declare_parameter(
            "output",
            "",
            ParameterDescriptor(
                description="bag folder to create (must not exist or be empty)", read_only=True
            ),
        ).value
        self.topics = set(
            self.declare_parameter(
                "topics",
                list(names.RECORDED_TOPICS),
                ParameterDescriptor(
                    description="topics to record as soon as they appear", read_only=True
                ),
            ).value
        )
        self.discover = self.declare_parameter(
            "discover",
            True,
            ParameterDescriptor(
                description="also record any new topic under /plant, /mpc, /learner, /prefmpc, "
                "/clock and every /<service>/_service_event",
                read_only=True,
            ),
        ).value
        flush_period = self.declare_parameter(
            "flush_period",
            0.5,
            ParameterDescriptor(
                description="seconds of wall time between chunk flushes and discovery checks "
                "(at most this much is lost if the recorder is killed)",
                read_only=True,
            ),
        ).value
        drain_period = self.declare_parameter(
            "drain_period",
            0.05,
            ParameterDescriptor(
                description="seconds of wall time between two drains of the recorded topics' "
                "queues (a killed recorder also loses what is queued)",
                read_only=True,
            ),
        ).value
        if not output:
            raise ValueError("parameter 'output' (the bag folder to write) is required")
        self.flush_period = flush_period
        self.bag = BagWriter(output, flush_period=flush_period)
        self.channels: dict[str, int] = {}  # topic -> bag channel id
        self._skipped: set[str] = set()
        self._drained: list[tuple[Subscription, int]] = []  # (subscription, bag channel id)
        self._drained_ids: set[int] = set()
        self._last_check = time.monotonic()
        # Wall-clock timer: with use_sim_time a /clock-driven timer would not flush on time.
        self.timer = self.create_timer(
            min(drain_period, flush_period),
            self.on_timer,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self.subscribe_new_topics()

    @property
    def subscriptions(self) -> Iterator[Subscription]:
        """The subscriptions executors wait on: not the recorded ones, which `drain` takes."""
        if len(self._drained_ids) == len(self._subscriptions):  # asked on every wait
            return iter(())
        return (s for s in super().subscriptions if id(s) not in self._drained_ids)

    def wants(self, topic: str) -> bool:
        if topic in self.topics:
            return True
        return self.discover and (
            topic == names.CLOCK_TOPIC
            or topic.startswith(names.DISCOVERED_NAMESPACES)
            or topic.endswith(names.SERVICE_EVENT_SUFFIX)
        )

    def on_timer(self) -> None:
        try:
            self.drain()
            if time.monotonic() - self._last_check >= self.flush_period:
                self._last_check = time.monotonic()
                self.bag.flush()
                self.subscribe_new_topics()
        except BagWriteError as error:
            self.stop_recording(error)
            raise

    def stop_recording(self, error: BagWriteError) -> None:
        """Say once why the bag cannot be written, and take nothing more to write."""
        self.timer.cancel()
        for sub, _ in self._drained:
            self.destroy_subscription(sub)
        self._drained.clear()
        self._drained_ids.clear()
        self.get_logger().error(
            f"{STOPPED}{error} (the disk is full or not writable); what was flushed before "
            f"stays readable (complete it with: prefmpc repair {self.bag.folder})"
        )

    def drain(self) -> int:
        """Write every message queued on the recorded topics, in receive-time order; returns
        how many."""
        batch = []
        for sub, channel in self._drained:
            handle = sub.handle
            try:
                with handle:
                    while (taken := handle.take_message(sub.msg_type, True)) is not None:
                        data, info = taken
                        batch.append((info["received_timestamp"], channel, data, info))
            except InvalidHandle:  # destroyed meanwhile
                continue
        batch.sort(key=itemgetter(0))
        now = time.time_ns()
        for received, channel, data, info in batch:
            # 0: a middleware that does not stamp; then the time of the drain.
            self.bag.write(channel, data, received or now, info["source_timestamp"] or None)
        return len(batch)

    def subscribe_new_topics(self) -> None:
        """Add a bag channel and a raw subscription for every wanted topic that has appeared."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or topic in self._skipped or not self.wants(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            ros_type = types[0]
            type_hash = str(publishers[0].topic_type_hash)
            try:
                msg_class = message_class(ros_type)
                channel = self.bag.add_topic(
                    topic,
                    ros_type,
                    [offered_qos(info) for info in publishers],
                    type_hash if type_hash.startswith("RIHS") else None,
                )
            except (ImportError, AttributeError, KeyError) as error:
                self.get_logger().error(f"not recording {topic}: unknown type {ros_type} ({error})")
                self._skipped.add(topic)
                continue
            self.channels[topic] = channel
            sub = self.create_subscription(
                msg_class,
                topic,
                partial(self.on_message, channel),
                subscription_qos(publishers),
                raw=True,
            )
            self._drained.append((sub, channel))
            self._drained_ids.add(id(sub))
            self.get_logger().info(f"recording {topic} [{ros_type}]")

    def on_message(self, channel: int, data: bytes) -> None:
        """Only if an executor calls it (the recorded subscriptions are hidden from them)."""
        self.bag.write(channel, data, time.time_ns())

    def destroy_node(self) -> None:
        if not self.bag.closed and self.bag.error is None:
            try:
                self.drain()
            except Exception as error:  # closing the bag matters more
                self.get_logger().error(f"last drain failed: {error}")
        super().destroy_node()
        self.bag.close()


def main(args: list[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM (exit 0, bag closed); external shutdown exits 1, a bag
    that cannot be written (full disk, read-only) EXIT_CANNOT_WRITE at once.

    rclpy's own signal handlers are off: they turn both signals into ExternalShutdownException.
    Python's handlers run between callbacks, so the wall-clock flush timer bounds the delay;
    only the first signal interrupts, so a burst of them cannot cut the bag's closing short.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    interrupt_once(signal.SIGINT, signal.SIGTERM)
    try:
        recorder = Recorder()
    except (FileExistsError, ValueError) as error:
        print(f"recorder: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(recorder)
    except KeyboardInterrupt:
        pass
    except ExternalShutdownException:
        return 1
    except BagWriteError:  # said by stop_recording
        return EXIT_CANNOT_WRITE
    finally:
        recorder.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
