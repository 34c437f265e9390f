"""The workspace is what colcon and ROS tools need, and each test process has its own ROS domain."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {
    "prefmpc_msgs": "ament_cmake",
    "prefmpc_common": "ament_python",
    "prefmpc_plant": "ament_python",
    "prefmpc_mpc": "ament_python",
    "prefmpc_learner": "ament_python",
    "prefmpc_human": "ament_python",
    "prefmpc_analysis": "ament_python",
    "prefmpc_bringup": "ament_python",
}


def test_colcon_finds_every_package_with_its_build_type():
    colcon = Path(sys.executable).with_name("colcon")
    out = subprocess.run(
        [str(colcon), "list"], cwd=ROOT / "ros2_ws", check=True, capture_output=True, text=True
    ).stdout
    rows = [line.split("\t") for line in out.splitlines()]
    found = {name: kind.strip("()").removeprefix("ros.") for name, _, kind in rows}
    assert found == PACKAGES


def test_package_manifests_are_format_3_and_valid():
    for name, build_type in PACKAGES.items():
        package = parse_package(ROOT / "src" / name / "package.xml")
        package.validate()
        assert package.package_format == 3
        assert package.get_build_type() == build_type
        if build_type == "ament_python":
            assert (ROOT / "src" / name / "resource" / name).is_file()
            assert f"$base/lib/{name}" in (ROOT / "src" / name / "setup.cfg").read_text()


# What a manifest names of what a package's modules import: ROS packages and prefmpc's own
# (the Python libraries come with the venv, or with rosdep keys that name no module).
ROS_MODULE = re.compile(
    r"^(prefmpc_\w+|rclpy|\w+_msgs|\w+_interfaces|ament_index_python|launch\w*)$"
)
MODULE_TEXT = re.compile(r"^(prefmpc_[a-z]+)\.\w+")  # "prefmpc_mpc.mpc_node:MPCNode", importlib


def imported_packages(package: str) -> set[str]:
    """Top-level ROS and prefmpc packages that the package's modules (not its tests) import,
    by an import statement or by name for importlib."""
    found = set()
    for path in (ROOT / "src" / package).rglob("*.py"):
        if "test" in path.relative_to(ROOT / "src" / package).parts or path.name == "setup.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                found.add(node.module.split(".")[0])
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                found.update(MODULE_TEXT.findall(node.value))
    return {name for name in found if ROS_MODULE.match(name)} - {package}


def test_every_manifest_declares_exactly_the_ros_packages_its_modules_import():
    for name, build_type in PACKAGES.items():
        if build_type != "ament_python":
            continue
        declared = {d.name for d in parse_package(ROOT / "src" / name / "package.xml").exec_depends}
        assert {d for d in declared if ROS_MODULE.match(d)} == imported_packages(name), name


def test_ros_traffic_is_isolated_per_test_process():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    mine = int(os.environ["ROS_DOMAIN_ID"])
    # A second pytest process on the machine claims a different domain id while this one holds its.
    probe = "from prefmpc_bringup.isolation import isolate; print(isolate())"
    other = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, check=True, capture_output=True, text=True
    )
    assert 1 <= mine <= 100
    assert int(other.stdout.strip()) != mine


def test_make_test_says_first_what_to_install_for_the_browser_test(tmp_path):
    import runpy

    check = runpy.run_path(str(ROOT / "tools" / "check_browser.py"))["missing"]
    assert check() is None  # this machine has them (.ci/run installs them)
    line = check(tmp_path / "chromium", tmp_path / "chromedriver")
    assert line.endswith("install them with: sudo apt-get install chromium chromium-driver")
    assert "\n" not in line
    makefile = (ROOT / "Makefile").read_text()
    recipe = makefile.split("\ntest:\n", 1)[1].splitlines()
    assert recipe[0].strip() == "@python3 tools/check_browser.py"  # before the 2-minute setup


def test_make_test_installs_the_browser_where_apt_get_needs_no_password():
    import runpy

    commands = runpy.run_path(str(ROOT / "tools" / "check_browser.py"))["install_commands"]
    everything = {"apt-get": "/usr/bin/apt-get", "sudo": "/usr/bin/sudo"}.get
    as_root = commands(0, everything)
    assert as_root == [
        ["apt-get", "update", "-qq"],
        ["apt-get", "install", "-y", "-qq", "chromium", "chromium-driver"],
    ]
    assert [c[:2] for c in commands(1000, everything)] == [["sudo", "-n"]] * 2  # never prompts
    assert commands(1000, {"apt-get": "/usr/bin/apt-get"}.get) is None  # no sudo: the message
    assert commands(0, {}.get) is None  # not Debian: the message
