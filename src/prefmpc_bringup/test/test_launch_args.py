"""What graph.launch.py derives (tested without `launch`, which PyPI does not have)."""

from __future__ import annotations

from pathlib import Path

from prefmpc_bringup.launch_args import learner_arguments, ros2bag_command, split_overrides
from prefmpc_bringup.params_file import default_params_file, shared
from prefmpc_common import names

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "graph.launch.py"


def test_ros2bag_records_every_topic_of_the_graph_with_the_episodes():
    command = ros2bag_command(Path("out/bag"))
    assert command[:7] == ["ros2", "bag", "record", "-s", "mcap", "-o", "out/bag"]
    assert set(command[7:]) == set(names.RECORDED_TOPICS)
    assert names.EPISODE_TOPIC in command
    assert '"/plant/' not in LAUNCH_FILE.read_text()  # no name typed twice


def test_launch_arguments_are_the_learners_parameters_and_shared_ones_reach_every_node():
    arguments = dict(learner_arguments())
    assert {"strategy", "iterations", "seed", "recipe", "horizon", "rho_grid"} <= set(arguments)
    given = {name: "" for name in arguments} | {"seed": "3", "horizon": "20", "eps": "0.1"}
    everyone, learner = split_overrides(given, shared(default_params_file()))
    assert everyone == {"horizon": 20, "eps": 0.1}
    assert learner == {"seed": 3}
