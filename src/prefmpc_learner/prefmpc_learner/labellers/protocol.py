"""The labeller contract: what answers a query, what it is built from, and what a label is."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, TypedDict, runtime_checkable

import numpy as np

from prefmpc_learner.trajectory import Trajectory

__all__ = [
    "FIRST",
    "LABELS",
    "SECOND",
    "TIE",
    "Band",
    "Labeller",
    "LabellerContext",
    "LabellerFactory",
]

FIRST = 1.0
"""The label of a query whose first run is preferred."""
SECOND = 0.0
"""The label of a query whose second run is preferred."""
TIE = 0.5
"""The label of a tie: the runs are equally good (trained as the soft label 0.5)."""
LABELS = (FIRST, SECOND, TIE)


class Band(TypedDict, total=False):
    """The settling band a page may draw: ``kind`` "norm" (||y||_2 <= eps) or "per_output"
    (|y_j| <= eps for each output j of ``outputs``, 0-based), with a ``caption``."""

    kind: Literal["norm", "per_output"]
    eps: float
    caption: str
    outputs: list[int]


@runtime_checkable
class Labeller(Protocol):
    """Answers "which of two runs from the same initial state is better?"."""

    def compare(self, first: Trajectory, second: Trajectory) -> float:
        """1.0 if ``first`` is preferred, 0.0 if ``second`` is, 0.5 for a tie."""
        ...

    def describe(self) -> dict[str, Any]:
        """At least ``name``, ``summary`` and ``band`` (a `Band` or None)."""
        ...


@dataclass(frozen=True, eq=False)
class LabellerContext:
    """What a labeller factory builds from.

    Attributes:
        plant: the plant of the runs (``nx, nu, ny``, ``C``, boxes, names; see PLAN.md).
        eps: the settling band of the experiment (output units).
        n_steps: the steps N of every run (a run has N inputs, N+1 states).
        rng: the generator of every random answer; a deterministic labeller never draws.
        options: the labeller's own options by name (each factory rejects names it does not
            take, naming them).
    """

    plant: Any
    eps: float
    n_steps: int
    rng: np.random.Generator
    options: Mapping[str, Any] = field(default_factory=dict)


LabellerFactory = Callable[[LabellerContext], Labeller]
"""What `LABELLERS` names and what an import path ``package.module:factory`` must give."""
