"""The plant registry: every plant by name, a YAML file, or a user's ``package.module:factory``.

The built-ins are registered here like any plugin, one line each: the paper's oscillating
masses, the YAML models in ``models/``, the MuJoCo plants. A name that is not registered is read
as a YAML file (``*.yaml``, or an existing file), else as an import path of a factory: a callable
that takes no arguments and returns the plant (a class with such a constructor is one), or the
plant object itself. Whatever a name stands for is checked before anyone uses it
(`check_plant`): the contract's attributes and their shapes, a finite model, an origin at rest,
and trial steps from X0 that must give finite states of the right size, one by one and
batched. Every failure is a `PlantError` that names the plant and what is wrong, raised before
a node starts or anything is recorded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from prefmpc_common.registry import Registry, RegistryError, is_import_path
from prefmpc_plant.linear import DEFAULT_PLANT, MODELS_DIR, LinearPlant, load_plant, resampled
from prefmpc_plant.nonlinear import NonlinearPlant, PlantStepError

__all__ = ["PLANTS", "PlantError", "check_plant", "make_plant", "plant_by_name"]

PLANTS = Registry(
    "plant",
    [
        (DEFAULT_PLANT, "prefmpc_plant.model:oscillating_masses",
         "the paper's three masses on springs, linear, nx=6 nu=2"),
        ("double_integrator", "prefmpc_plant.shipped:double_integrator",
         "a 1 kg mass on a frictionless line, linear (YAML), nx=2 nu=1"),
        ("cartpole", "prefmpc_plant.mujoco_models:cartpole",
         "MuJoCo cart-pole balanced upright, |F| <= 10 N, nx=4 nu=1"),
        ("planar_quadrotor", "prefmpc_plant.mujoco_models:planar_quadrotor",
         "MuJoCo planar quadrotor hovering, two rotors, nx=6 nu=2"),
    ],
)  # fmt: skip
"""The built-in plants: adding one is a module (or a YAML file in models/) and a line here."""

TRIAL_STEPS = 3
"""Steps of the trial runs `check_plant` makes from each trial state."""


class PlantError(ValueError):
    """A plant that cannot be used: the message names it and says why."""


def plant_by_name(name: str = DEFAULT_PLANT) -> Any:
    """The checked plant ``name`` stands for (see the module docstring): a `LinearPlant` or a
    `NonlinearPlant` (typed Any: most callers use the contract's attributes alone)."""
    text = str(name)
    if text in PLANTS or (is_import_path(text) and not Path(text).is_file()):
        try:
            target = PLANTS.load(text)
        except RegistryError as exc:
            raise PlantError(str(exc)) from exc
        plant = _built(text, target)
    elif text.endswith((".yaml", ".yml")) or Path(text).is_file():
        try:
            plant = load_plant(text)
        except ValueError as exc:
            raise PlantError(f"plant {text!r}: {exc}") from exc
    else:
        shipped = sorted(p.stem for p in MODELS_DIR.glob("*.yaml"))
        raise PlantError(
            f"unknown plant {text!r}: choose from {', '.join(PLANTS.names())}, give a YAML "
            f"file (the models in {MODELS_DIR}: {', '.join(shipped)}) or an import path "
            "'package.module:factory' (docs/plants.md)"
        )
    return check_plant(plant, text)


def make_plant(name: str = DEFAULT_PLANT, ts: float = 0.0) -> Any:
    """`plant_by_name`, with the control period ``ts`` when ``ts`` > 0 and not the plant's."""
    plant = plant_by_name(name)
    if ts <= 0 or ts == plant.Ts:
        return plant
    try:
        if isinstance(plant, LinearPlant):
            return check_plant(resampled(name, plant, ts), name)
        with_period = getattr(plant, "with_period", None)
        if with_period is None:
            raise ValueError(f"it has no with_period(ts) to be sampled at {ts} s")
        return check_plant(with_period(ts), name)
    except ValueError as exc:
        if isinstance(exc, PlantError):
            raise
        raise PlantError(f"plant {name!r}: {exc}") from exc


def _built(name: str, target: Any) -> Any:
    """The plant of a registered target or import path: called when it is a factory."""
    if isinstance(target, (LinearPlant, NonlinearPlant)):
        return target
    if not callable(target):
        raise PlantError(f"plant {name!r}: {target!r} is neither a plant nor a factory of one")
    try:
        return target()
    except Exception as exc:  # a user's factory: whatever it raised, named
        raise PlantError(f"plant {name!r}: its factory raised {exc!r}") from exc


def check_plant(plant: Any, name: str) -> Any:
    """``plant`` if it fulfils the plant contract (docs/plants.md), else a PlantError naming
    ``name``: a LinearPlant (validated when built) or a NonlinearPlant whose `dynamics` (not
    `step`) is its own, whose origin is at rest, and whose trial steps from the corners and
    the centre of X0, with zero and extreme inputs, give finite states, batched as one by one."""
    if isinstance(plant, LinearPlant):
        return plant
    if not isinstance(plant, NonlinearPlant):
        raise PlantError(
            f"plant {name!r}: got a {type(plant).__name__}; a plant is a "
            "prefmpc_plant.LinearPlant or a subclass of prefmpc_plant.NonlinearPlant"
        )
    if type(plant).step is not NonlinearPlant.step or (
        type(plant).step_batch is not NonlinearPlant.step_batch
    ):
        raise PlantError(
            f"plant {name!r}: implement dynamics(x, u) (and dynamics_batch), not step: "
            "step is the checked entry point that holds a state outside the region"
        )
    nx, nu = plant.nx, plant.nu
    X0 = np.vstack([plant.x0_min, 0.5 * (plant.x0_min + plant.x0_max), plant.x0_max])
    inputs = [np.zeros(nu), np.asarray(plant.u_min), np.asarray(plant.u_max)]
    try:
        rest = plant.step(np.zeros(nx), np.zeros(nu))
        if np.max(np.abs(rest)) > 1e-6:
            raise PlantError(
                f"plant {name!r}: its origin is not at rest (one step from x = 0 with u = 0 ends "
                f"at {np.array2string(rest, precision=4)}); states and inputs are deviations "
                "from the operating point, which must be an equilibrium"
            )
        for u in inputs:
            X = X0.copy()
            U = np.tile(u, (X.shape[0], 1))
            for _ in range(TRIAL_STEPS):
                one = np.stack([plant.step(x, v) for x, v in zip(X, U, strict=True)])
                batch = plant.step_batch(X, U)
                if not np.allclose(batch, one, rtol=1e-9, atol=1e-12):
                    raise PlantError(
                        f"plant {name!r}: its batched step differs from the step one by one "
                        f"by {np.max(np.abs(batch - one)):.3g}"
                    )
                X = one
    except PlantStepError as exc:
        raise PlantError(str(exc)) from exc
    return plant
