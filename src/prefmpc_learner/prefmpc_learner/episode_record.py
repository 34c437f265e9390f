"""One episode as the plant reports it (`/plant/episode`), checked against what the learner asked.

ROS-free, so the learner node stays a thin layer: it converts the message, this checks its sizes
and values and whether every input came from the expected objective.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prefmpc_learner.trajectory import Trajectory


class MalformedEpisodeError(ValueError):
    """An episode record that does not fit the episode asked for; the text says why."""


@dataclass(frozen=True)
class EpisodeRecord:
    """States x_0..x_N, inputs u_0..u_{N-1} and the theta version behind each input."""

    episode_id: int
    x: np.ndarray
    u: np.ndarray
    versions: np.ndarray

    @classmethod
    def from_flat(
        cls,
        episode_id: int,
        n_steps: int,
        nx: int,
        nu: int,
        x: Sequence[float],
        u: Sequence[float],
        versions: Sequence[int],
    ) -> EpisodeRecord:
        """Rebuild the row-major arrays of a message; MalformedEpisodeError if they do not fit
        an episode of `n_steps` steps of a (nx, nu) plant or are not finite."""
        for name, values, size in (
            ("x", x, (n_steps + 1) * nx),
            ("u", u, n_steps * nu),
            ("theta_versions", versions, n_steps),
        ):
            if len(values) != size:
                raise MalformedEpisodeError(
                    f"episode {episode_id}: {name} has {len(values)} values, "
                    f"{n_steps} steps of nx={nx}, nu={nu} need {size}"
                )
        X = np.asarray(x, dtype=float).reshape(n_steps + 1, nx)
        U = np.asarray(u, dtype=float).reshape(n_steps, nu)
        if not (np.isfinite(X).all() and np.isfinite(U).all()):
            raise MalformedEpisodeError(f"episode {episode_id}: x or u has non-finite values")
        return cls(episode_id, X, U, np.asarray(versions, dtype=np.int64))

    def mixed_versions(self, expected: int) -> list[int]:
        """Theta versions seen other than `expected` (empty when the episode is clean)."""
        return sorted(set(self.versions.tolist()) - {expected})

    def trajectory(self, controller: str, theta_version: int) -> Trajectory:
        return Trajectory(x=self.x, u=self.u, controller=controller, theta_version=theta_version)
