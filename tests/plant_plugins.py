"""A user's plants for the tests, loaded by import path (``plant_plugins:<factory>``) as a user's
own would be: a good nonlinear one and one whose step fails during a run."""

from __future__ import annotations

import numpy as np

from prefmpc_plant import LinearPlant, NonlinearPlant


def _model() -> LinearPlant:
    return LinearPlant(
        A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.005], [0.1]], C=[[1.0, 0.0]], Ts=0.1,
        u_min=-1.0, u_max=1.0, x_min=-np.inf, x_max=np.inf, x0_min=-0.5, x0_max=0.5,
        name="cart_with_drag", state_names=("p", "v"), output_names=("p",),
        input_names=("F",), state_units=("m", "m/s"), output_units=("m",), input_units=("N",),
    )  # fmt: skip


class CartWithDrag(NonlinearPlant):
    """A 1 kg cart with quadratic air drag, pushed by a force: its MPC's model drops the drag.
    ``fail_beyond``: the step raises once |p| exceeds it (a user's bug, for the fault tests)."""

    def __init__(self, fail_beyond: float = np.inf) -> None:
        super().__init__(_model(), region_max=[3.0, 3.0])
        self.fail_beyond = fail_beyond

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if abs(x[0]) > self.fail_beyond:
            raise FloatingPointError("the drag model overflowed")
        v = x[1] + 0.1 * (u[0] - 0.8 * x[1] * abs(x[1]))
        return np.array([x[0] + 0.1 * v, v])


def cart_with_drag() -> CartWithDrag:
    return CartWithDrag()


def failing_cart() -> CartWithDrag:
    """Passes the check (its trial steps from X0 stay within 1 m) and fails later in a run."""
    return CartWithDrag(fail_beyond=1.0)
