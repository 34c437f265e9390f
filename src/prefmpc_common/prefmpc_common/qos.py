"""The QoS profiles of the graph's topics, shared by every node.

A QoS mismatch in ROS 2 fails silently (no match, no data), so each kind of topic has one
profile here and every publisher and subscriber of it uses that one.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
PENDING_QOS = LATCHED_QOS
# /clock: rclpy's time source subscribes best effort, depth 1; reliable publishing is compatible.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Service introspection events (requests and responses on /<service>/_service_event).
EVENT_QOS = STREAM_QOS
