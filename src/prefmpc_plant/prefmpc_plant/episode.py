"""Episodes of a plant: start from x0, advance one step per input, count missed inputs, and keep
the record of the episode (states, inputs applied, the theta version behind each input), and
the step at which a nonlinear plant left its recoverable region (`left_at`).

The plant node is a thin layer over this; keeping the bookkeeping here makes it testable without
ROS and keeps the node the only integrator of the dynamics in the graph.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_plant.linear import LinearPlant

MAX_STEPS = 100_000
"""Steps an episode may have: its record is kept in memory and sent as one message."""


class EpisodeError(ValueError):
    """A reset or an input that the plant refuses; the message says why."""


class EpisodeRunner:
    """The state of the current episode of one plant.

    An input outside the input box is applied saturated to it, as an actuator applies its limit
    (the MPC's inputs are inside the box already; a foreign publisher's are clipped, and the
    episode's record holds the input as applied); a non-finite input or one of the wrong size is
    refused with the reason. `total_steps` counts steps over all episodes, so that sim
    time (`total_steps * Ts`) is monotone across episodes. `states`, `inputs` and `versions`
    hold the episode so far (rows 0..step of states, 0..step-1 of the others). `left_at` is
    the first step whose state lies outside the plant's recoverable region (None: inside so
    far; the plant holds such a state, `prefmpc_plant.nonlinear`). A plant's step that fails
    raises its `prefmpc_plant.nonlinear.PlantStepError`, the episode unchanged.
    """

    def __init__(self, plant: Any, default_steps: int) -> None:
        if not 1 <= default_steps <= MAX_STEPS:
            raise EpisodeError(f"n_steps must be in [1, {MAX_STEPS}], got {default_steps}")
        self.plant = plant
        self.default_steps = default_steps
        self.episode_id = 0
        self.step = 0
        self.n_steps = 0
        self.missed = 0
        self.total_steps = 0
        self.purpose = ""
        self.left_at: int | None = None
        self._watch = not isinstance(plant, LinearPlant)  # a linear plant has no region
        self.states = np.zeros((1, plant.nx))
        self.inputs = np.zeros((0, plant.nu))
        self.versions = np.zeros(0, dtype=np.uint32)

    @property
    def active(self) -> bool:
        """True while the episode still needs inputs."""
        return self.episode_id > 0 and self.step < self.n_steps

    @property
    def x(self) -> np.ndarray:
        """The current state x_step (a view into `states`)."""
        return self.states[self.step]

    @property
    def sim_time(self) -> float:
        """Simulated time [s] of the current state."""
        return self.total_steps * self.plant.Ts

    def start(self, episode_id: int, x0: np.ndarray, n_steps: int = 0, purpose: str = "") -> None:
        """Begin episode `episode_id` at `x0`, which must lie in the initial-state box X0."""
        x0 = np.asarray(x0, dtype=float)
        if episode_id < 1:
            raise EpisodeError(f"episode_id must be >= 1, got {episode_id}")
        if episode_id == self.episode_id:
            raise EpisodeError(f"episode {episode_id} was already started; use a new id")
        if x0.shape != (self.plant.nx,):
            raise EpisodeError(f"x0 must have {self.plant.nx} values, got {x0.size}")
        if not np.all(np.isfinite(x0)):
            raise EpisodeError("x0 has non-finite values")
        if not self.plant.contains_x0(x0, tol=1e-9):
            outside = np.flatnonzero((x0 < self.plant.x0_min) | (x0 > self.plant.x0_max))
            lo, hi = self.plant.x0_min, self.plant.x0_max
            detail = ", ".join(
                f"x0[{i}]={x0[i]:.6g} not in [{lo[i]:.6g}, {hi[i]:.6g}]" for i in outside
            )
            raise EpisodeError(f"x0 is outside the initial-state box X0: {detail}")
        if not 0 <= n_steps <= MAX_STEPS:
            raise EpisodeError(
                f"steps of an episode (a reset's horizon) must be in [0, {MAX_STEPS}] "
                f"(0 = default), got {n_steps}"
            )
        self.episode_id = episode_id
        self.step = 0
        self.n_steps = n_steps or self.default_steps
        self.missed = 0
        self.purpose = purpose
        self.left_at = None
        self.states = np.empty((self.n_steps + 1, self.plant.nx))
        self.states[0] = x0
        self.inputs = np.empty((self.n_steps, self.plant.nu))
        self.versions = np.zeros(self.n_steps, dtype=np.uint32)

    def applied_input(self, u: np.ndarray) -> np.ndarray:
        """The input as the plant applies it: saturated to the input box (an actuator limit, not
        a refusal); EpisodeError when it is not nu finite values."""
        u = np.asarray(u, dtype=float)
        if u.shape != (self.plant.nu,):
            raise EpisodeError(f"u must have {self.plant.nu} values, got {u.size}")
        if not np.isfinite(u).all():
            raise EpisodeError("u has non-finite values")
        # np.clip's value, without its dispatch overhead (this runs twice per lockstep tick)
        return np.minimum(np.maximum(u, self.plant.u_min), self.plant.u_max)

    def advance(self, u: np.ndarray, theta_version: int = 0) -> np.ndarray:
        """Apply `u` (from a control made with `theta_version`) for one step; returns the new
        state."""
        if not self.active:
            raise EpisodeError("no active episode")
        u = self.applied_input(u)
        t = self.step
        self.states[t + 1] = self.plant.step(self.states[t], u)
        self.inputs[t] = u
        self.versions[t] = theta_version
        if self._watch and self.left_at is None and not self.plant.recoverable(self.states[t + 1]):
            self.left_at = t + 1
        self.step = t + 1
        self.total_steps += 1
        return self.x

    def advance_holding(self) -> np.ndarray:
        """Realtime mode with no input for this step: hold the last one (zero input, version 0,
        at the first step) and count a miss."""
        self.missed += 1
        if self.step == 0:
            return self.advance(np.zeros(self.plant.nu))
        return self.advance(self.inputs[self.step - 1], int(self.versions[self.step - 1]))
