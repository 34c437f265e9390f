"""The YAML models shipped in ``models/`` as factories, for the plant registry: the attribute
``<stem>`` of this module loads ``models/<stem>.yaml``."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from prefmpc_plant.linear import MODELS_DIR, LinearPlant, load_plant


def __getattr__(stem: str) -> Callable[[], LinearPlant]:
    path = MODELS_DIR / f"{stem}.yaml"
    if stem.startswith("_") or not path.is_file():
        raise AttributeError(f"no YAML model {stem!r} in {MODELS_DIR}")
    return partial(load_plant, path)
