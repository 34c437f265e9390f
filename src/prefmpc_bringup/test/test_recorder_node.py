"""The recorder on real rclpy: topics, a latched theta from before it started, service events.

Bags are read back with rosbags' AnyReader only; bytes are compared with rosbags' CDR of the
published values, which tests/test_interfaces.py proves equal to rclpy's wire bytes.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
import yaml
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState
from rosbags.highlevel import AnyReader

from prefmpc_bringup.recorder_node import Recorder
from prefmpc_bringup.typestore import prefmpc_typestore, rosbags_type
from prefmpc_common.interfaces import message_class
from prefmpc_msgs.msg import Control, ObjectiveParams, PlantState
from prefmpc_msgs.srv import ResetEpisode
from ros_helpers import fill, owned, spin_until, to_rosbags

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def make_recorder(context, output, **params) -> Recorder:
    overrides = [Parameter("output", value=str(output))]
    overrides += [Parameter(name, value=value) for name, value in params.items()]
    return Recorder(context=context, parameter_overrides=overrides)


def wire_bytes(msg, ros_type: str) -> bytes:
    store = prefmpc_typestore()
    name = rosbags_type(ros_type)
    return store.serialize_cdr(to_rosbags(msg, name, store), name)


def test_message_class_finds_messages_and_service_parts():
    assert message_class("prefmpc_msgs/msg/PlantState") is PlantState
    assert message_class("prefmpc_msgs/srv/ResetEpisode_Event") is ResetEpisode.Event
    assert message_class("prefmpc_msgs/srv/ResetEpisode_Request") is ResetEpisode.Request


@pytest.fixture(params=["single", "events"])
def any_executor(request, ros_context):
    """Both executors a one-process graph can run on (`prefmpc run --executor`)."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    kind = {"single": SingleThreadedExecutor, "events": EventsExecutor}[request.param]
    with owned(kind(context=ros_context)) as executor:
        yield executor


def test_records_topics_latched_theta_and_service_events(ros_context, any_executor, tmp_path):
    """Theta is latched before the recorder starts; /mpc/control appears after it started."""
    executor = any_executor
    graph = rclpy.create_node("graph", context=ros_context)
    executor.add_node(graph)
    theta_pub = graph.create_publisher(ObjectiveParams, "/mpc/theta", LATCHED)
    theta = fill(ObjectiveParams(), seed=1)
    theta_pub.publish(theta)  # before the recorder exists: only transient local delivers it
    state_pub = graph.create_publisher(PlantState, "/plant/state", RELIABLE)
    requests = []

    def reset(request, response):
        requests.append(request)
        response.accepted = True
        response.initial.episode_id = request.episode_id
        return response

    service = graph.create_service(ResetEpisode, "/plant/reset", reset)
    service.configure_introspection(graph.get_clock(), RELIABLE, ServiceIntrospectionState.CONTENTS)
    client = graph.create_client(ResetEpisode, "/plant/reset")

    recorder = make_recorder(ros_context, tmp_path / "bag")
    executor.add_node(recorder)
    control_pub = graph.create_publisher(Control, "/mpc/control", RELIABLE)
    spin_until(
        executor,
        lambda: all(
            graph.count_subscribers(topic) == 1
            for topic in (
                "/mpc/theta",
                "/plant/state",
                "/mpc/control",
                "/plant/reset/_service_event",
            )
        ),
    )
    states = [fill(PlantState(), seed=10 + i) for i in range(5)]
    controls = [fill(Control(), seed=20 + i) for i in range(5)]
    for state, control in zip(states, controls, strict=True):
        state_pub.publish(state)
        control_pub.publish(control)
    spin_until(executor, client.service_is_ready)
    for episode in (1, 2):
        request = fill(ResetEpisode.Request(), seed=30 + episode)
        request.episode_id = episode
        future = client.call_async(request)
        spin_until(executor, future.done)
    spin_until(executor, lambda: recorder.bag.metadata()["message_count"] == 1 + 10 + 4)
    executor.remove_node(recorder)
    recorder.destroy_node()  # closes the bag

    with AnyReader([tmp_path / "bag"]) as reader:
        by_topic: dict[str, list[bytes]] = {}
        for connection, _, data in reader.messages():
            by_topic.setdefault(connection.topic, []).append(data)
        events = [
            reader.deserialize(data, rosbags_type("prefmpc_msgs/srv/ResetEpisode_Event"))
            for data in by_topic["/plant/reset/_service_event"]
        ]
        types = {c.topic: c.msgtype for c in reader.connections}
    assert by_topic["/mpc/theta"] == [wire_bytes(theta, "prefmpc_msgs/msg/ObjectiveParams")]
    assert by_topic["/plant/state"] == [
        wire_bytes(s, "prefmpc_msgs/msg/PlantState") for s in states
    ]
    assert by_topic["/mpc/control"] == [wire_bytes(c, "prefmpc_msgs/msg/Control") for c in controls]
    assert types["/plant/reset/_service_event"] == "prefmpc_msgs/srv/ResetEpisode_Event"
    # per call: REQUEST_RECEIVED (1) with the request, then RESPONSE_SENT (2) with the response
    assert [(e.info.event_type, e.info.sequence_number) for e in events] == [
        (1, 1),
        (2, 1),
        (1, 2),
        (2, 2),
    ]
    assert [e.request[0].episode_id for e in events if e.info.event_type == 1] == [1, 2]
    assert [e.request[0].purpose for e in events if e.info.event_type == 1] == [
        r.purpose for r in requests
    ]
    assert [e.response[0].initial.episode_id for e in events if e.info.event_type == 2] == [1, 2]

    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    topics = {
        t["topic_metadata"]["name"]: t["topic_metadata"]
        for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]
    }
    (theta_qos,) = topics["/mpc/theta"]["offered_qos_profiles"]
    assert (theta_qos["reliability"], theta_qos["durability"]) == ("reliable", "transient_local")
    # type hashes are the ones the publishers announce (ROS's own, also for service events,
    # whose hash only the MCAP channel carries: see BagWriter.add_topic)
    announced = {
        topic: str(graph.get_publishers_info_by_topic(topic)[0].topic_type_hash)
        for topic in ("/plant/state", "/plant/reset/_service_event")
    }
    assert topics["/plant/state"]["type_description_hash"] == announced["/plant/state"]
    with (tmp_path / "bag" / "bag_0.mcap").open("rb") as f:
        channels = {c.topic: c.metadata for c in make_reader(f).get_summary().channels.values()}
    assert {topic: channels[topic]["topic_type_hash"] for topic in announced} == announced


def test_refuses_missing_output_and_a_non_empty_folder(ros_context, tmp_path):
    with pytest.raises(ValueError, match="output"):
        make_recorder(ros_context, "")
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "old_0.mcap").write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="not overwriting"):
        make_recorder(ros_context, tmp_path / "bag")
    assert (tmp_path / "bag" / "old_0.mcap").read_bytes() == b"keep me"


def flushed_count(path: Path) -> int:
    """Messages already on disk in a bag still being written (no footer yet)."""
    count = 0
    with path.open("rb") as f:
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                count += 1
        except McapError:  # the end of what is written so far
            pass
    return count


def test_sigterm_closes_the_bag(ros_context, executor, tmp_path):
    """The recorder executable stopped by SIGTERM exits 0 with a complete bag."""
    graph = rclpy.create_node("graph", context=ros_context)
    executor.add_node(graph)
    state_pub = graph.create_publisher(PlantState, "/plant/state", RELIABLE)
    bag = tmp_path / "bag"
    params = ["-p", f"output:={bag}", "-p", "flush_period:=0.2"]
    process = subprocess.Popen(
        [sys.executable, "-m", "prefmpc_bringup.recorder_node", "--ros-args", *params]
    )
    try:
        spin_until(executor, lambda: state_pub.get_subscription_count() == 1, timeout=60)
        states = [fill(PlantState(), seed=i) for i in range(3)]
        for state in states:
            state_pub.publish(state)
        spin_until(executor, lambda: flushed_count(bag / "bag_0.mcap") == len(states))
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=30) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()

    with AnyReader([bag]) as reader:
        recorded = [data for c, _, data in reader.messages() if c.topic == "/plant/state"]
    assert recorded == [wire_bytes(s, "prefmpc_msgs/msg/PlantState") for s in states]
