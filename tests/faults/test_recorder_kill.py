"""A recorder SIGKILLed mid-write: its bag reads back (truncated), and what is lost is at most the
last `flush_period` before the kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rosbags.highlevel import AnyReader

from fault_helpers import TALLY, wait_for
from prefmpc_analysis.recording import read
from prefmpc_bringup.cli import main
from prefmpc_bringup.typestore import prefmpc_typestore
from prefmpc_common import names, qos
from prefmpc_msgs.msg import PlantState

FLUSH = 0.5  # s: the recorder's flush_period
SLACK = 0.3  # s: its drain period (0.05 s) and a busy 2-core machine
RATE = 200.0  # states per second


def test_a_killed_recorder_loses_at_most_its_flush_period(ros_context, executor, tmp_path):
    bag = tmp_path / "bag"
    log = (tmp_path / "recorder.log").open("w")
    recorder = subprocess.Popen(
        [str(Path(sys.executable).with_name("recorder")), "--ros-args",
         "-p", f"output:={bag}", "-p", f"flush_period:={FLUSH}"],
        stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    node = rclpy.create_node("steady_plant", context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(PlantState, names.STATE_TOPIC, qos.STREAM_QOS)
    try:
        assert wait_for(executor, lambda: pub.get_subscription_count() > 0, timeout=60)
        sent: list[float] = []  # wall time of each step
        start = time.monotonic()
        while time.monotonic() - start < 3.0:
            pub.publish(PlantState(episode_id=1, step=len(sent), horizon=10**6, x=[0.0] * 6))
            sent.append(time.time())
            executor.spin_once(timeout_sec=1.0 / RATE)
        killed_at = time.time()
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        log.close()

    recording = read(bag)
    assert recording.truncated
    steps = {recording.decode(m).step for m in recording.messages if m.topic == names.STATE_TOPIC}
    # (the first half second: the recorder's subscription still matching the publisher)
    due = [i for i, t in enumerate(sent) if t - sent[0] > 0.5 and t < killed_at - FLUSH - SLACK]
    missing = [i for i in due if i not in steps]
    assert due
    assert not missing, f"{len(missing)} of {len(due)} states older than the flush period lost"
    lost = len(sent) - len(steps)
    assert lost <= (FLUSH + SLACK) * RATE + 0.5 * RATE
    # `prefmpc repair` makes it a complete rosbag2 folder that rosbags reads
    repaired = tmp_path / "repaired"
    assert main(["repair", str(bag), "--out", str(repaired)]) == 0
    with AnyReader([repaired], default_typestore=prefmpc_typestore()) as reader:
        assert reader.message_count == len(recording.messages)
        assert {c.topic for c in reader.connections} == set(recording.topics)
    TALLY["SIGKILL recorder mid-write"].update(
        {"injected": 1, "states sent": len(sent), "states lost": lost,
         "lost older than flush_period": len(missing)}
    )  # fmt: skip
