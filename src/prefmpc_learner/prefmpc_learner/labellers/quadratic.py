"""Tastes "state_heavy", "input_heavy" and "relative_motion": quadratic costs of a run.

J = sum_{t=1}^{N} z_t' Q z_t + sum_{t=0}^{N-1} v_t' R v_t on the plant's scaled states
z_t = x_t / s_x and inputs v_t = u_t / s_u (`options.Units`; x_0 is shared by the two runs of a
query and left out). The smaller J wins; equal costs: a tie. One JND: a cost 10% higher.

- "state_heavy": Q = I, R = 1e-3 I: deviation a thousand times dearer than effort.
- "input_heavy": Q = I, R = 1e3 I: effort a thousand times dearer than deviation.
- "relative_motion": Q = C_s' (D'D + 0.1 I) C_s on the scaled outputs C_s = diag(1/s_y) C,
  D the differences of neighbouring outputs (y_j - y_{j+1}), R = I: what matters is how the
  outputs move against each other (a spring's stretch, a formation's shape), their common
  motion much less; with one output, 0.1 y'y. Cross terms no diagonal cost has.

Options ``state_weight`` and ``input_weight`` scale Q and R.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from prefmpc_learner.labellers.measures import quadratic
from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.options import Units, number, read_options
from prefmpc_learner.labellers.protocol import LabellerContext
from prefmpc_learner.labellers.scored import RELATIVE, ScoredTaste

__all__ = [
    "InputHeavy",
    "QuadraticCost",
    "RelativeMotion",
    "StateHeavy",
    "make_input_heavy",
    "make_relative_motion",
    "make_state_heavy",
]


class QuadraticCost(ScoredTaste):
    """A quadratic cost of the scaled states and inputs (module docstring); ``Q`` and ``R``
    weigh the scaled variables."""

    scale = RELATIVE
    base_weights: ClassVar[tuple[float, float]] = (1.0, 1.0)

    def __init__(
        self,
        Q: np.ndarray,
        R: np.ndarray,
        units: Units,
        noise: Noise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(noise, rng)
        self.Q, self.R, self.units = np.asarray(Q, float), np.asarray(R, float), units

    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return quadratic(x[:, 1:] / self.units.x, self.Q) + quadratic(u / self.units.u, self.R)

    def options(self) -> dict[str, Any]:
        return {"Q": self.Q.tolist(), "R": self.R.tolist()}


class StateHeavy(QuadraticCost):
    name = "state_heavy"
    summary = "the smaller quadratic cost wins, states weighted 1000x the inputs"
    base_weights = (1.0, 1e-3)


class InputHeavy(QuadraticCost):
    name = "input_heavy"
    summary = "the smaller quadratic cost wins, inputs weighted 1000x the states"
    base_weights = (1.0, 1e3)


class RelativeMotion(QuadraticCost):
    name = "relative_motion"
    summary = "the smaller cost of neighbouring outputs' differences wins (cross terms)"
    held_out = True


def _weights(context: LabellerContext, taste: type[QuadraticCost]) -> tuple[dict, Noise]:
    q, r = taste.base_weights
    own, noise = read_options(context, taste.name, {"state_weight": q, "input_weight": r})
    for key in own:
        own[key] = number(own[key], key, taste.name, positive=True)
    return own, noise


def _diagonal(context: LabellerContext, taste: type[QuadraticCost]) -> QuadraticCost:
    own, noise = _weights(context, taste)
    plant = context.plant
    Q, R = own["state_weight"] * np.eye(plant.nx), own["input_weight"] * np.eye(plant.nu)
    return taste(Q, R, Units.of(plant), noise, context.rng)


def make_state_heavy(context: LabellerContext) -> QuadraticCost:
    return _diagonal(context, StateHeavy)


def make_input_heavy(context: LabellerContext) -> QuadraticCost:
    return _diagonal(context, InputHeavy)


def make_relative_motion(context: LabellerContext) -> QuadraticCost:
    own, noise = _weights(context, RelativeMotion)
    plant, units = context.plant, Units.of(context.plant)
    ny = int(np.shape(plant.C)[0])
    D = np.eye(ny)[:-1] - np.eye(ny, k=1)[:-1]
    # the output cost in the scaled states z = x / s_x: y / s_y = diag(1/s_y) C diag(s_x) z
    Cz = (np.asarray(plant.C, float) * units.x) / units.y[:, None]
    Q = own["state_weight"] * Cz.T @ (D.T @ D + 0.1 * np.eye(ny)) @ Cz
    R = own["input_weight"] * np.eye(plant.nu)
    return RelativeMotion(0.5 * (Q + Q.T), R, units, noise, context.rng)
