"""A node in this process and a node in a second OS process talk over a topic and a service."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from prefmpc_msgs.msg import Control, PlantState
from prefmpc_msgs.srv import ResetEpisode
from ros_helpers import spin_until

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
PEER = Path(__file__).with_name("ros_peer.py")


def test_topic_and_service_across_processes(ros_context, executor):
    peer = subprocess.Popen([sys.executable, str(PEER)])
    try:
        node = rclpy.create_node("local", context=ros_context)
        executor.add_node(node)
        controls: list[Control] = []
        node.create_subscription(Control, "/peer/control", controls.append, RELIABLE)
        state = node.create_publisher(PlantState, "/peer/state", RELIABLE)
        reset = node.create_client(ResetEpisode, "/peer/reset")
        spin_until(executor, lambda: state.get_subscription_count() == 1, timeout=60)
        spin_until(executor, lambda: node.count_publishers("/peer/control") == 1, timeout=60)
        # Graph discovery can run ahead of endpoint matching: the peer's reader may not have
        # matched this writer yet, and a volatile sample sent before that is lost. Resend until
        # the echo arrives (the echo of every copy is the same).
        resend = node.create_timer(
            0.5, lambda: state.publish(PlantState(episode_id=7, step=3, x=[0.5, -0.25, 0.0]))
        )
        spin_until(executor, lambda: controls)
        resend.cancel()
        echoed = controls[0]
        assert (echoed.episode_id, echoed.step, list(echoed.u)) == (7, 3, [0.5, -0.25])

        spin_until(executor, reset.service_is_ready, timeout=60)
        future = reset.call_async(ResetEpisode.Request(episode_id=9, x0=[0.1, 0.2]))
        spin_until(executor, future.done)
        answer = future.result()
        assert answer.accepted
        assert answer.reason == "peer accepted episode 9"
        assert list(answer.initial.x) == [0.1, 0.2]
        assert peer.wait(timeout=30) == 0
    finally:
        if peer.poll() is None:
            peer.kill()
            peer.wait()
