"""What a taste's factory reads from its context: options, outputs by name, the plant's units.

Tastes are defined for any plant (any nx, nu, ny). Where a taste adds quantities of different
units (states, inputs, outputs) it divides each by the plant's own scale of it (`Units`): the
largest |x_i| over the initial-state box X0 for a state, half the width of the input box for an
input, the largest |C_j x| over X0 for an output (exact for a box symmetric about 0, a bound
otherwise); so "a weight of 1000 on the states" means the same on every plant.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.labellers.noise import NOISE_OPTIONS, Noise
from prefmpc_learner.labellers.protocol import LabellerContext

__all__ = ["Units", "number", "output_index", "output_names", "read_options"]


def read_options(
    context: LabellerContext, name: str, defaults: Mapping[str, Any]
) -> tuple[dict[str, Any], Noise]:
    """The taste's own options (``defaults`` overridden by the context's) and its person
    model; an option the taste does not take is an error that names the taste and its options.
    """
    given = dict(context.options)
    unknown = sorted(set(given) - set(defaults) - set(NOISE_OPTIONS))
    if unknown:
        takes = ", ".join([*defaults, *NOISE_OPTIONS])
        raise ValueError(f"labeller {name!r}: unknown option(s) {unknown}; it takes {takes}")
    own = {k: given.get(k, v) for k, v in defaults.items()}
    try:
        noise = Noise.from_options({k: given[k] for k in NOISE_OPTIONS if k in given})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"labeller {name!r}: {exc}") from None
    return own, noise


def number(value: Any, option: str, taste: str, *, positive: bool = False) -> float:
    """The option ``value`` as a finite float (> 0 if ``positive``, else >= 0), or an error
    naming the taste and the option."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if isinstance(value, bool) or not np.isfinite(x) or x < 0.0 or (positive and x == 0.0):
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"labeller {taste!r}: {option} must be a number {bound}, got {value!r}")
    return x


def output_names(plant: Any) -> tuple[str, ...]:
    """The plant's output names (its ``output_names``, else "y1".."y<ny>")."""
    ny = int(np.shape(plant.C)[0])
    names = getattr(plant, "output_names", None)
    return tuple(names) if names else tuple(f"y{j + 1}" for j in range(ny))


def output_index(plant: Any, output: int | str, taste: str) -> int:
    """The 0-based index of ``output``: an index, or one of the plant's output names."""
    names = output_names(plant)
    if isinstance(output, str) and output in names:
        return names.index(output)
    try:
        j = int(output)
    except (TypeError, ValueError):
        j = -1
    if isinstance(output, bool) or not 0 <= j < len(names) or str(output) != str(j):
        raise ValueError(
            f"labeller {taste!r}: output {output!r} is neither an index in "
            f"0..{len(names) - 1} nor one of {list(names)}"
        )
    return j


def _positive(a: np.ndarray) -> np.ndarray:
    """``a`` with every entry that is zero or not finite replaced by 1 (no scale known)."""
    return np.where(np.isfinite(a) & (a > 0.0), a, 1.0)


@dataclass(frozen=True)
class Units:
    """The plant's scale of each state, input and output (module docstring)."""

    x: np.ndarray
    u: np.ndarray
    y: np.ndarray

    @classmethod
    def of(cls, plant: Any) -> Units:
        half_x0 = np.maximum(
            np.abs(np.asarray(plant.x0_min, float)), np.abs(np.asarray(plant.x0_max, float))
        )
        half_u = 0.5 * (np.asarray(plant.u_max, float) - np.asarray(plant.u_min, float))
        y = np.abs(np.asarray(plant.C, float)) @ half_x0
        return cls(x=_positive(half_x0), u=_positive(half_u), y=_positive(y))
