"""Test isolation for real rclpy: every pytest process gets its own ROS 2 domain on localhost.

The environment is set here, at import, before any test imports rclpy, so that every Context
created in this process, and every subprocess a test starts, discovers only localhost peers in a
domain that no other process on the machine holds (see prefmpc_bringup.isolation).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

from prefmpc_bringup.isolation import isolate

ROS_DOMAIN_ID = isolate()
os.environ["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
if "ROS_LOG_DIR" not in os.environ:  # rcl's logs of this test run, removed when it ends
    os.environ["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="prefmpc-ros-log-")
    atexit.register(shutil.rmtree, os.environ["ROS_LOG_DIR"], ignore_errors=True)


@pytest.fixture
def ros_context():
    """A fresh rclpy Context for one test, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


@pytest.fixture
def executor(ros_context):
    """A SingleThreadedExecutor on the test's Context; nodes added to it are destroyed after."""
    from rclpy.executors import SingleThreadedExecutor

    from ros_helpers import owned

    with owned(SingleThreadedExecutor(context=ros_context)) as ex:
        yield ex
