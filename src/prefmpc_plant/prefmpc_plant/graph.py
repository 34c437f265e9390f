"""Names and QoS profiles of the prefmpc graph's topics and services, shared by every node.

One place so that publishers and subscribers always agree: a QoS mismatch in ROS 2 fails
silently (no match, no data), and a topic renamed in one node only would do the same.
"""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

STATE_TOPIC = "/plant/state"
EPISODE_TOPIC = "/plant/episode"
CONTROL_TOPIC = "/mpc/control"
THETA_TOPIC = "/mpc/theta"
THETA_STATUS_TOPIC = "/mpc/theta_status"
PLANT_STATUS_TOPIC = "/plant/status"
LEARNER_STATUS_TOPIC = "/learner/status"
PENDING_TOPIC = "/prefmpc/pending"
CLOCK_TOPIC = "/clock"
RESET_SERVICE = "/plant/reset"
COMPARE_SERVICE = "/prefmpc/compare"
ANSWER_SERVICE = "/prefmpc/answer"

# States and controls: every one matters in lockstep (the loop waits for it), so reliable, with a
# queue deep enough for a realtime burst.
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# The current value matters, also to a node that starts late: theta, learner status.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# Pending preference queries: one PendingSet message holds all of them, so the latest message is
# the current state, and a late web page or labeller gets exactly that one.
PENDING_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# /clock: rclpy's time source subscribes best effort, depth 1; reliable publishing is compatible.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Service introspection events (requests and responses on /<service>/_service_event).
EVENT_QOS = STREAM_QOS
