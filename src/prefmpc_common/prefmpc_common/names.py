"""The graph's topic and service names, plain strings without rclpy.

The recorder, the launch file, the analysis of a recording and the tests take every name from
here, so a name renamed in one place is renamed everywhere (a subscriber of a misspelt topic
gets no data and no error).
"""

from __future__ import annotations

STATE_TOPIC = "/plant/state"
EPISODE_TOPIC = "/plant/episode"
PLANT_STATUS_TOPIC = "/plant/status"
CONTROL_TOPIC = "/mpc/control"
THETA_TOPIC = "/mpc/theta"
THETA_STATUS_TOPIC = "/mpc/theta_status"
LEARNER_STATUS_TOPIC = "/learner/status"
LEARNER_PROGRESS_TOPIC = "/learner/progress"
PENDING_TOPIC = "/prefmpc/pending"
LABELLER_TOPIC = "/prefmpc/labeller"
CLOCK_TOPIC = "/clock"

RESET_SERVICE = "/plant/reset"
COMPARE_SERVICE = "/prefmpc/compare"
ANSWER_SERVICE = "/prefmpc/answer"
WITHDRAW_SERVICE = "/prefmpc/withdraw"

SERVICE_EVENT_SUFFIX = "/_service_event"
"""Jazzy's service introspection publishes each request and response on <service> + this."""


def service_events(service: str) -> str:
    """The introspection topic of `service`, where its requests and responses are published."""
    return service + SERVICE_EVENT_SUFFIX


SERVICES = (RESET_SERVICE, COMPARE_SERVICE, ANSWER_SERVICE, WITHDRAW_SERVICE)
TOPICS = (
    STATE_TOPIC,
    EPISODE_TOPIC,
    PLANT_STATUS_TOPIC,
    CONTROL_TOPIC,
    THETA_TOPIC,
    THETA_STATUS_TOPIC,
    LEARNER_STATUS_TOPIC,
    LEARNER_PROGRESS_TOPIC,
    PENDING_TOPIC,
    LABELLER_TOPIC,
    CLOCK_TOPIC,
)
RECORDED_TOPICS = (*TOPICS, *(service_events(s) for s in SERVICES))
"""Everything a recording of the graph holds: every topic and every service's events."""
DISCOVERED_NAMESPACES = ("/plant/", "/mpc/", "/learner/", "/prefmpc/")
"""A recorder with discovery on also records any new topic under these (and every service's
events), so a topic added to the graph is recorded before it is added above."""
