"""What graph.launch.py derives (tested without `launch`, which PyPI does not have)."""

from __future__ import annotations

from pathlib import Path

import pytest

from prefmpc_bringup.launch_args import (
    graph_overrides,
    learner_arguments,
    ros2bag_command,
    split_overrides,
)
from prefmpc_bringup.params_file import default_params_file, sections, shared
from prefmpc_common import names
from prefmpc_plant.registry import PlantError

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


def test_a_plant_argument_sets_every_nodes_model_and_its_defaults_where_none_is_given():
    names_ = {name: "" for name, _ in learner_arguments()}
    given = names_ | {"horizon": "25"}
    everyone, learner = graph_overrides(given, "cartpole", default_params_file())
    assert everyone["model"] == "cartpole"
    assert everyone["horizon"] == 25  # given: it beats the plant's 20
    assert everyone["n_steps"] == 40  # the cart-pole's own
    assert everyone["eps"] == 0.05
    assert learner["c0_log10_range"] == [-2.0, 2.0]


def test_no_plant_argument_keeps_the_files_plant_and_a_bad_one_says_why():
    names_ = {name: "" for name, _ in learner_arguments()}
    everyone, _ = graph_overrides(names_, "", default_params_file())
    assert "model" not in everyone  # graph.yaml's plant, the masses, whose defaults it holds
    file_values = sections(default_params_file())["/**"]
    assert all(file_values[name] == value for name, value in everyone.items())
    with pytest.raises(PlantError, match="no_such_plant"):
        graph_overrides(names_, "no_such_plant", default_params_file())


def test_the_launch_file_declares_the_plant_arguments_and_can_leave_the_plant_node_out():
    text = LAUNCH_FILE.read_text()
    compile(text, str(LAUNCH_FILE), "exec")
    for name in ("plant", "external_plant"):
        assert f'DeclareLaunchArgument(\n                "{name}"' in text
    assert 'arg("external_plant")' in text
    assert 'graph_overrides(given, arg("plant")' in text
