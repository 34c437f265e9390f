"""What graph.launch.py derives from the configuration schema, importable without `launch`:
the learner's launch arguments (every ALConfig field), the parameters a plant brings, and the
`ros2 bag record` command."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from prefmpc_bringup.params_file import ALL_NODES, plant_defaults, sections, shared
from prefmpc_common.names import RECORDED_TOPICS
from prefmpc_learner.config.settings import AL_SETTINGS, DEFAULT_STRATEGY, GRAPH_STRATEGIES
from prefmpc_plant.model import DEFAULT_PLANT


def learner_arguments() -> list[tuple[str, str]]:
    """(name, description) of each learner launch argument; an argument left empty ("") keeps
    the parameter file's value, as `prefmpc run` does with a flag not given."""
    strategy = ("strategy", f"one of {GRAPH_STRATEGIES} [{DEFAULT_STRATEGY}]")
    return [strategy, *((s.name, f"{s.description} [{s.default}]") for s in AL_SETTINGS)]


def split_overrides(
    values: dict[str, str], shared: set[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The launch arguments that were given (YAML values), as the parameters of every node (the
    ones the parameter file shares under /**) and the learner's own."""
    given = {name: yaml.safe_load(text) for name, text in values.items() if text != ""}
    everyone = {k: v for k, v in given.items() if k in shared}
    return everyone, {k: v for k, v in given.items() if k not in shared}


def graph_overrides(
    values: dict[str, str], plant: str, graph_yaml: Path
) -> tuple[dict[str, Any], dict[str, Any]]:
    """`split_overrides` of the launch arguments given, with the plant: ``plant`` (a name, a
    YAML file or ``package.module:factory``; "" keeps the file's) as every node's ``model``,
    and its learning defaults for what the arguments leave open, as `prefmpc run --plant`
    does. PlantError with the reason for a plant that cannot be built."""
    everyone, own = split_overrides(values, shared(graph_yaml))
    if plant:
        everyone["model"] = plant
    model = str(everyone.get("model") or sections(graph_yaml).get(ALL_NODES, {}).get("model")
                or DEFAULT_PLANT)  # fmt: skip
    for node, defaults in plant_defaults(model, set(everyone) | set(own)).items():
        (everyone if node == ALL_NODES else own).update(defaults)
    return everyone, own


def ros2bag_command(out: Path) -> list[str]:
    """`ros2 bag record` of every topic a recording of the graph holds."""
    return ["ros2", "bag", "record", "-s", "mcap", "-o", str(out), *RECORDED_TOPICS]
