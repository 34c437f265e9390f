"""Plants whose dynamics is not their MPC's model: a user's Python plant, or MuJoCo's.

A `NonlinearPlant` has its own `dynamics` x+ = f(x, u) over one period Ts and a linear `model`
(a `prefmpc_plant.model.LinearPlant`): the linearization at the operating point that the MPC
predicts with, the boxes, X0 and the names. States and inputs are deviations from the operating
point, so that the MPC regulates to x = 0, u = 0, which must be an equilibrium.

The recoverable region is a box on the states (``region_min``, ``region_max``; +-inf: no bound),
e.g. a pole within 0.8 rad of upright. Leaving it is absorbing: the step that leaves it ends in
the plant at rest there (`at_rest`: a mechanical plant keeps its positions, its velocities are
zero: the pole lies where it fell), and `step` holds that state for the rest of the episode;
the applied inputs are recorded as they came. So a fallen pole is an outcome of the plant
itself, the same in every path (the graph's plant node, `simulate`, the batched closed loop),
never a crash: the trajectory keeps its length, stays finite, and shows where the plant left
(`left_region`); a labeller sees a run that never settles, the page marks the step.

`step` is the checked entry point: it calls `dynamics` (or `dynamics_batch`) and turns an
exception, a wrong shape or a non-finite value into a `PlantStepError` that names the plant,
the state and the input. Subclasses implement `dynamics`, never `step`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from prefmpc_plant.linear import LinearPlant, learning_defaults

__all__ = ["NonlinearPlant", "PlantStepError", "left_region"]


class PlantStepError(RuntimeError):
    """A plant's step that raised or returned garbage; the message names the plant and why."""


class NonlinearPlant:
    """A plant stepped by its own `dynamics`, with the linear `model` as the MPC's model.

    Args:
        model: the linearization at the operating point (A, B, C at Ts), the boxes U, X, X0
            and the names and units; every attribute of the plant contract not given here is
            the model's.
        name: the plant's name (default: the model's).
        region_min, region_max: the recoverable region (a box on x; default: all of R^nx); X0
            must lie inside it.
        defaults: learning defaults (`prefmpc_plant.model.LEARNING_DEFAULTS`; default: the
            model's).
    """

    linear = False

    def __init__(
        self,
        model: LinearPlant,
        *,
        name: str | None = None,
        region_min: Any = -np.inf,
        region_max: Any = np.inf,
        defaults: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(model, LinearPlant):
            raise TypeError(f"model must be a LinearPlant, got {type(model).__name__}")
        self.model = model
        self.name = str(name if name is not None else model.name)
        lo = np.broadcast_to(np.asarray(region_min, dtype=np.float64), (model.nx,)).copy()
        hi = np.broadcast_to(np.asarray(region_max, dtype=np.float64), (model.nx,)).copy()
        if np.isnan(lo).any() or np.isnan(hi).any() or (lo >= hi).any():
            raise ValueError(f"plant {self.name!r}: region_min < region_max needed, elementwise")
        if (model.x0_min <= lo).any() or (model.x0_max >= hi).any():
            raise ValueError(f"plant {self.name!r}: X0 must lie strictly inside the region")
        lo.setflags(write=False)
        hi.setflags(write=False)
        self.region_min, self.region_max = lo, hi
        self._bounded = bool(np.isfinite(lo).any() or np.isfinite(hi).any())
        if defaults is None:
            self.defaults = model.defaults
        else:
            self.defaults = learning_defaults(defaults)

    # ---- the contract, from the model ------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        """A, B, C, Ts, the boxes, nx, nu, ny, the names and units: the model's."""
        model = self.__dict__.get("model")
        if name in _FROM_MODEL and model is not None:
            return getattr(model, name)
        raise AttributeError(f"{type(self).__name__!r} has no attribute {name!r}")

    def sample_x0(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` initial states uniform in X0 (as `LinearPlant.sample_x0`), shape (n, nx)."""
        return self.model.sample_x0(rng, n)

    def contains_x0(self, x: np.ndarray, tol: float = 1e-12) -> bool | np.ndarray:
        return self.model.contains_x0(x, tol)

    def output(self, x: np.ndarray) -> np.ndarray:
        """y = C x: outputs are a linear function of the state (a selection, for MuJoCo)."""
        return self.model.output(x)

    def recoverable(self, x: np.ndarray) -> np.ndarray:
        """Whether x (..., nx) lies in the recoverable region (one bool per leading index)."""
        x = np.asarray(x, dtype=np.float64)
        return np.all((x >= self.region_min) & (x <= self.region_max), axis=-1)

    def _inside(self, x: np.ndarray) -> bool:
        """`recoverable` of one state (nx,), without its generality (the per-tick path)."""
        return not self._bounded or bool(
            (x >= self.region_min).all() and (x <= self.region_max).all()
        )

    def at_rest(self, x: np.ndarray) -> np.ndarray:
        """The state (..., nx) in which a plant that left its region at x is held: x itself
        by default; a subclass may stop its motion (it must stay outside the region)."""
        return x

    # ---- dynamics: what a subclass implements -----------------------------------------------
    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(t + Ts) from x (nx,) with u (nu,) held over the period; the subclass's."""
        raise NotImplementedError(f"{type(self).__name__} must implement dynamics(x, u)")

    def dynamics_batch(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """`dynamics` of every row of X (B, nx), U (B, nu); a subclass may do them at once."""
        rows = [self.dynamics(x, u) for x, u in zip(X, U, strict=True)]
        return np.stack([np.asarray(r, dtype=np.float64) for r in rows])

    # ---- the checked steps ----------------------------------------------------------------
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x+ of one period: `dynamics`, or x itself outside the recoverable region (absorbing);
        PlantStepError when the dynamics raises or gives anything but nx finite values."""
        x = np.asarray(x, dtype=np.float64)
        if not self._inside(x):
            return x.copy()
        try:
            out = np.asarray(self.dynamics(x, np.asarray(u, dtype=np.float64)), dtype=np.float64)
        except Exception as exc:  # a user's step: whatever it raised, named
            raise PlantStepError(self._where(x, u, f"raised {exc!r}")) from exc
        if out.shape != (self.nx,) or not np.isfinite(out).all():
            raise PlantStepError(self._where(x, u, self._garbage(out, (self.nx,))))
        return out if self._inside(out) else self._rest(out[None])[0]

    def step_batch(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """`step` of every row of X (B, nx) with U (B, nu), the members in the region stepped
        together by `dynamics_batch`, equal to `step` row by row."""
        X = np.asarray(X, dtype=np.float64)
        U = np.asarray(U, dtype=np.float64)
        out = X.copy()
        live = np.flatnonzero(self.recoverable(X))
        if live.size == 0:
            return out
        Xl, Ul = X[live], U[live]
        try:
            new = np.asarray(self.dynamics_batch(Xl, Ul), dtype=np.float64)
        except Exception as exc:  # as in step
            raise PlantStepError(self._where(Xl, Ul, f"raised {exc!r}", together=True)) from exc
        if new.shape != (live.size, self.nx):
            raise PlantStepError(
                self._where(Xl, Ul, self._garbage(new, (live.size, self.nx)), together=True)
            )
        finite = np.isfinite(new).all(axis=1)
        if not finite.all():
            row = int(np.argmin(finite))
            raise PlantStepError(self._where(Xl[row], Ul[row], self._garbage(new[row], ())))
        left = ~self.recoverable(new)
        if left.any():
            new[left] = self._rest(new[left])
        out[live] = new
        return out

    def _rest(self, X: np.ndarray) -> np.ndarray:
        """`at_rest` of the states X (k, nx) that left the region, checked to stay outside."""
        rest = np.array(self.at_rest(X.copy()), dtype=np.float64)
        if rest.shape != X.shape or not np.isfinite(rest).all() or self.recoverable(rest).any():
            raise PlantStepError(
                f"plant {self.name!r}: at_rest must give finite states outside the region, "
                f"got {np.array2string(rest[0], precision=4)} from {X[0]}"
            )
        return rest

    def _where(self, x: np.ndarray, u: Any, what: str, *, together: bool = False) -> str:
        x = np.atleast_2d(x)
        u = np.atleast_2d(np.asarray(u, dtype=np.float64))
        many = f"; the first of {x.shape[0]} states stepped together" if together else ""
        return (
            f"plant {self.name!r}: its step {what} (at x = {np.array2string(x[0], precision=4)}"
            f", u = {np.array2string(u[0], precision=4)}{many})"
        )

    @staticmethod
    def _garbage(out: np.ndarray, shape: tuple[int, ...]) -> str:
        """What is wrong with a step's result ``out``; ``shape`` () when only its values are."""
        if shape and out.shape != shape:
            return f"returned shape {out.shape}, expected {shape}"
        return f"returned non-finite values {np.array2string(out.ravel()[:8], precision=4)}"


_FROM_MODEL = frozenset(
    {
        "A", "B", "C", "Ts", "nx", "nu", "ny", "u_min", "u_max", "x_min", "x_max", "x0_min",
        "x0_max", "has_state_box", "state_names", "output_names", "input_names",
        "state_units", "output_units", "input_units",
    }
)  # fmt: skip


def left_region(plant: Any, x: np.ndarray) -> int | None:
    """The first step of the states x (N+1, nx) outside the plant's recoverable region, or None
    when the run stayed inside (always, for a plant without a region)."""
    recoverable = getattr(plant, "recoverable", None)
    if recoverable is None:
        return None
    outside = np.flatnonzero(~np.asarray(recoverable(np.asarray(x, dtype=np.float64))))
    return int(outside[0]) if outside.size else None
