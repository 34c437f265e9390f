"""The native-ROS path: `colcon build` of ros2_ws builds every package into the standard spaces.

This uses the venv's ROS 2 Jazzy (wheels) as the underlay, as a native install would use
/opt/ros/jazzy; the build and install spaces are kept in ros2_ws/, so later runs are incremental.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WS = ROOT / "ros2_ws"
VENV = Path(sys.prefix)


def test_colcon_build_installs_every_package_and_the_node_scripts():
    env = dict(
        os.environ,
        CMAKE_PREFIX_PATH=str(VENV),
        AMENT_PREFIX_PATH=str(VENV),
        PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ['PATH']}",
    )
    subprocess.run(
        [str(VENV / "bin" / "colcon"), "build", "--event-handlers", "console_direct-",
         "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
        cwd=WS, env=env, check=True, capture_output=True,
    )  # fmt: skip
    install = WS / "install"
    assert (install / "setup.sh").is_file()
    assert (install / "prefmpc_bringup" / "lib" / "prefmpc_bringup" / "prefmpc").is_file()
    packages = ("common", "plant", "mpc", "learner", "human", "analysis", "bringup")
    for name in (f"prefmpc_{p}" for p in packages):
        marker = install / name / "share" / "ament_index" / "resource_index" / "packages" / name
        assert marker.is_file()
    site = install / "prefmpc_msgs" / "lib" / "python3.11" / "site-packages"
    probe = "import prefmpc_msgs.msg as m, sys; print(m.__file__); print(m.PlantState().horizon)"
    out = subprocess.run(
        [sys.executable, "-c", probe],
        env=dict(env, PYTHONPATH=str(site), LD_LIBRARY_PATH=f"{install / 'prefmpc_msgs' / 'lib'}"),
        check=True, capture_output=True, text=True,
    ).stdout.split()  # fmt: skip
    assert out[0].startswith(str(site))
    assert out[1] == "0"
