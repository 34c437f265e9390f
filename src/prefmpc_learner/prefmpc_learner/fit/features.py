"""What the model of the answers sees of a run: time profiles of its outputs and inputs, by block.

A person judging a plot of a run sees each output and each input over time. A profile is a
row of features in named blocks, each the logarithm of an energy per step (log, so that a run
that settles ten times smaller counts as much late as early, and a settled run stays finite
with `PROFILE_FLOOR`):

- ``output``: log(||y_t||^2 + f), t = 0..N, the outputs together (the paper's band reads
  ||y||_2), and ``input``: log(||u_t||^2 + f), t = 0..N-1. These two are the first model's
  whole profile (`label_model`), per step.
- ``outputs``: each output alone, log(y_jt^2 + f), and ``inputs``: each input alone; only
  when there are several, and pooled in time (below).
- ``rate``: log(||u_t - u_{t-1}||^2 + f), t = 0..N-1 with u_{-1} = 0: how the inputs move.
- ``overshoot``: each output's excursion past the target, log(max(0, -y_jt sign(y_j0))^2 + f):
  a run that crosses the target (zero) and comes back from the other side.

The per-output, per-input, rate and overshoot blocks are pooled in time: each column is the
weighted mean of a block's values under one of `POOL` hat functions (a partition of unity over
the steps, knots evenly spread), so that what a block adds stays small beside
the labels a person gives (a few to a few tens): a model that tells the outputs apart needs
``ny x POOL`` weights, not ``ny x (N + 1)``.

``monotone`` blocks (``output``, ``outputs``, ``overshoot``) are those in which a larger
value means farther from the target: the model may constrain their weights to be >= 0, so it
never prefers a run for being farther from the target at some time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["BLOCKS", "MONOTONE", "POOL", "PROFILE_FLOOR", "ProfileLayout", "hat_basis"]

PROFILE_FLOOR = 1e-12
"""Added to the energies before the logarithm: an output or input below 1e-6 (in its units)
counts as zero, so an exactly settled run gives finite features."""
POOL = 6
"""Hat functions pooling the per-component blocks in time (knots evenly over the steps)."""
BLOCKS = ("output", "input", "outputs", "inputs", "rate", "overshoot")
MONOTONE = frozenset({"output", "outputs", "overshoot"})


def hat_basis(n: int, k: int) -> np.ndarray:
    """(n, k) piecewise-linear hats with k knots evenly over the steps 0..n-1 (each row sums to
    1): column j pools the steps near knot j."""
    t = np.arange(n, dtype=float)
    knots = np.linspace(0.0, n - 1.0, k)
    width = knots[1] - knots[0] if k > 1 else float(n)
    return np.maximum(0.0, 1.0 - np.abs(t[:, None] - knots[None, :]) / width)


@dataclass(frozen=True)
class ProfileLayout:
    """The blocks of the profiles of runs of ``n_steps`` steps with ``ny`` outputs and ``nu``
    inputs: their names, widths and columns. Single-component blocks ("outputs" with one
    output) are left out: they would repeat "output"."""

    n_steps: int
    ny: int
    nu: int

    @property
    def pool(self) -> int:
        """Hats per pooled block: `POOL`, or one per step for runs of fewer steps."""
        return min(POOL, self.n_steps)

    @cached_property
    def widths(self) -> dict[str, int]:
        n, k = self.n_steps, self.pool
        widths = {"output": n + 1, "input": n}
        if self.ny > 1:
            widths["outputs"] = self.ny * k
        if self.nu > 1:
            widths["inputs"] = self.nu * k
        widths["rate"] = k
        widths["overshoot"] = self.ny * k
        return widths

    @property
    def blocks(self) -> tuple[str, ...]:
        return tuple(self.widths)

    @property
    def width(self) -> int:
        return sum(self.widths.values())

    def columns(self, blocks: Sequence[str]) -> np.ndarray:
        """The column indices of ``blocks`` (in layout order)."""
        out, start = [], 0
        for name, w in self.widths.items():
            if name in blocks:
                out.append(np.arange(start, start + w))
            start += w
        return np.concatenate(out) if out else np.zeros(0, dtype=int)

    def monotone(self, blocks: Sequence[str]) -> np.ndarray:
        """Whether each column of ``columns(blocks)`` belongs to a monotone block."""
        return np.concatenate(
            [np.full(w, n in MONOTONE) for n, w in self.widths.items() if n in blocks]
            or [np.zeros(0, dtype=bool)]
        )

    @cached_property
    def _pools(self) -> tuple[np.ndarray, np.ndarray]:
        """The pooling matrices (T, POOL) of the N + 1 states' and the N inputs' steps: hats
        normalized to weighted means."""
        hats = hat_basis(self.n_steps + 1, self.pool), hat_basis(self.n_steps, self.pool)
        return hats[0] / hats[0].sum(axis=0), hats[1] / hats[1].sum(axis=0)

    def profiles(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(n, width) profiles of runs with outputs ``y`` (n, N + 1, ny) and inputs ``u``
        (n, N, nu)."""
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        n = y.shape[0]
        pool_y, pool_u = self._pools
        y2, u2 = y * y, u * u
        parts = [np.log(y2.sum(axis=2) + PROFILE_FLOOR), np.log(u2.sum(axis=2) + PROFILE_FLOOR)]
        if self.ny > 1:  # (n, T, ny) pooled over T: (n, ny, POOL)
            parts.append(np.einsum("ntj,tk->njk", np.log(y2 + PROFILE_FLOOR), pool_y))
        if self.nu > 1:
            parts.append(np.einsum("nti,tk->nik", np.log(u2 + PROFILE_FLOOR), pool_u))
        du = np.diff(u, axis=1, prepend=0.0)
        parts.append(np.log((du * du).sum(axis=2) + PROFILE_FLOOR) @ pool_u)
        past = np.maximum(0.0, -y * np.sign(y[:, :1, :]))
        parts.append(np.einsum("ntj,tk->njk", np.log(past * past + PROFILE_FLOOR), pool_y))
        return np.concatenate([p.reshape(n, -1) for p in parts], axis=1)

    def of_trajectories(self, trajs: Sequence, C: np.ndarray) -> np.ndarray:
        """`profiles` of `Trajectory` objects (outputs y = C x)."""
        y = np.stack([t.x for t in trajs]) @ np.asarray(C, dtype=float).T
        return self.profiles(y, np.stack([t.u for t in trajs]))
