"""The graph's parameter file (ROS 2 format) read without rclpy: what it sets for each node.

`graph.yaml` holds only what differs from the defaults of the configuration dataclasses and the
values that several nodes share, once, under ``/**`` (rcl applies that section to every node).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from prefmpc_plant.registry import plant_by_name

ALL_NODES = "/**"
RENAMED = {
    ("plant", "horizon"): "the plant's episode length is now 'n_steps' (a shared value, under "
    "/**); 'horizon' is only the MPC's prediction horizon",
}
"""Parameters renamed since a release: (node, old name) -> what to write instead."""


def default_params_file() -> Path:
    """The graph's parameter file shipped with this package."""
    return Path(str(resources.files("prefmpc_bringup") / "config" / "graph.yaml"))


def sections(path: Path) -> dict[str, dict[str, Any]]:
    """Node name (or ``/**``) -> its ``ros__parameters``."""
    data = yaml.safe_load(path.read_text()) or {}
    result = {}
    for name, section in data.items():
        key = name if name == ALL_NODES else name.lstrip("/")
        result[key] = dict((section or {}).get("ros__parameters") or {})
    return result


def shared(path: Path) -> set[str]:
    """The parameters that the file sets for every node."""
    return set(sections(path).get(ALL_NODES, {}))


def given(path: Path, node: str) -> dict[str, Any]:
    """What the file sets for `node`: its ``/**`` values, then its own."""
    found = sections(path)
    return {**found.get(ALL_NODES, {}), **found.get(node, {})}


def check_renamed(node: str, parameters: dict[str, Any]) -> None:
    """SystemExit with the new name for a parameter that was renamed."""
    for name in parameters:
        if (node, name) in RENAMED:
            raise SystemExit(f"prefmpc run: {node}.{name}: {RENAMED[node, name]}")


def plant_defaults(model: str, chosen: set[str]) -> dict[str, dict[str, Any]]:
    """The learning defaults of the plant ``model`` (`prefmpc_plant.model.LEARNING_DEFAULTS`)
    that ``chosen`` (the parameters the user set) leaves open, by node: the values the graph's
    file shares under ``/**`` for every node, the others the learner's. PlantError (from
    `prefmpc_plant.registry.plant_by_name`) for a plant that cannot be built."""
    plant = plant_by_name(model)
    everyone = shared(default_params_file())
    result: dict[str, dict[str, Any]] = {}
    for name, value in plant.defaults.items():
        if name not in chosen:
            node = ALL_NODES if name in everyone else "learner"
            result.setdefault(node, {})[name] = list(value) if isinstance(value, tuple) else value
    return result
