"""Plants for prefmpc: linear models (the paper's oscillating masses, YAML files), nonlinear
plants stepped by MuJoCo or by a user's own Python class, the plant registry, the plant node.

The contract every plant fulfils is in docs/plants.md; `NonlinearPlant` is the base class of a
user's plant, `prefmpc_plant.registry.plant_by_name` resolves a name, a YAML file or an import
path ``package.module:factory`` to a checked plant. MuJoCo is imported only with a MuJoCo plant.
"""

from prefmpc_plant.model import (
    DEFAULT_PLANT,
    LinearPlant,
    discretize,
    load_plant,
    oscillating_masses,
    plant_by_name,
    plant_from_dict,
)
from prefmpc_plant.nonlinear import NonlinearPlant, PlantStepError, left_region

__all__ = [
    "DEFAULT_PLANT",
    "LinearPlant",
    "NonlinearPlant",
    "PlantStepError",
    "discretize",
    "left_region",
    "load_plant",
    "oscillating_masses",
    "plant_by_name",
    "plant_from_dict",
]
