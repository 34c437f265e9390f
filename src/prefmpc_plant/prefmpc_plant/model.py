"""Which plant the nodes use (`PlantConfig`: a name, a YAML file or an import path, and Ts) and
the names of every linear model (`prefmpc_plant.linear`), where they have always been imported
from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from prefmpc_common.config import settings
from prefmpc_plant.linear import (
    DEFAULT_PLANT,
    LEARNING_DEFAULTS,
    MODELS_DIR,
    NAME_FIELDS,
    LinearPlant,
    discretize,
    learning_defaults,
    load_plant,
    oscillating_masses,
    oscillating_masses_continuous,
    plant_from_dict,
)
from prefmpc_plant.registry import make_plant, plant_by_name

__all__ = [
    "DEFAULT_PLANT",
    "LEARNING_DEFAULTS",
    "MODELS_DIR",
    "NAME_FIELDS",
    "PLANT_SETTINGS",
    "LinearPlant",
    "PlantConfig",
    "discretize",
    "learning_defaults",
    "load_plant",
    "make_plant",
    "oscillating_masses",
    "oscillating_masses_continuous",
    "plant_by_name",
    "plant_from_dict",
]


@dataclass(frozen=True)
class PlantConfig:
    """Which plant every node uses (the plant, the MPC's prediction model, the labellers' C)."""

    model: str = DEFAULT_PLANT
    ts: float = 0.0

    def plant(self) -> Any:
        """The checked plant (`prefmpc_plant.registry.make_plant`)."""
        return make_plant(self.model, self.ts)


PLANT_SETTINGS = settings(
    PlantConfig,
    {
        "model": "the plant: a registered name (oscillating_masses, double_integrator, cartpole, "
        "planar_quadrotor), a YAML file, or package.module:factory (docs/plants.md)",
        "ts": "sampling time Ts [s]; 0 = the plant's own",
    },
)
"""The parameters of every node that needs the plant (shared in graph.yaml under /**)."""
