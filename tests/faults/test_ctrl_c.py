"""Ctrl-C on a node process, as a terminal and `ros2 launch` deliver it (the terminal's SIGINT
to the whole process group, then launch's own, and more while the node cleans up): the node
exits 0 without a traceback."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy

from fault_helpers import tally

BIN = Path(sys.executable).parent


@pytest.mark.parametrize(
    ("node", "ready", "code"),
    [("plant", "lockstep mode", 0), ("oracle", None, 0), ("learner", None, 1)],
)
def test_repeated_ctrl_c_ends_a_node_cleanly(node, ready, code, tmp_path, ros_context):
    """(The learner's exit code 1 says that its run did not finish.)"""
    log = tmp_path / f"{node}.log"
    with log.open("w") as out:
        process = subprocess.Popen([str(BIN / node)], stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        probe = rclpy.create_node("ctrl_c_probe", context=ros_context)
        try:  # up: in the ROS graph (and, for the plant, its start logged)
            while node not in probe.get_node_names() or (
                ready is not None and ready not in log.read_text()
            ):
                assert process.poll() is None, log.read_text()
                assert time.monotonic() < deadline, log.read_text()
                time.sleep(0.05)
        finally:
            probe.destroy_node()
        time.sleep(1.0)  # spinning
        for _ in range(40):  # Ctrl-C, launch's SIGINT, and more during the cleanup
            if process.poll() is not None:
                break
            process.send_signal(signal.SIGINT)
            time.sleep(0.005)
        assert process.wait(timeout=30) == code, log.read_text()
    finally:
        if process.poll() is None:
            process.kill()
    assert "Traceback" not in log.read_text(), log.read_text()
    tally(f"Ctrl-C burst ({node})", "clean exit")
