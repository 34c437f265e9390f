"""Person models: how a person's answers depart from their taste, for any scored taste.

The taste gives each query a difference ``d`` in just noticeable differences (JNDs, the unit
its `scored.Scale` states; d > 0: the first run is better). A `Noise` turns ``d`` into a label,
in this order (every random draw from the labeller's generator: one number per query for each
step that is on, in this order, and none for a step that is off):

1. ``tie_band``: if |d| <= tie_band the runs count as equal and the taste's tie rule decides
   (deterministically; 0 = only exactly equal scores);
2. ``beta`` (Bradley-Terry): otherwise P(first) = sigmoid(beta * d) instead of the hard
   decision d > 0; ``temperature`` T is the same as beta = 1/T, so temperature 1 is a person
   who confuses runs one JND apart 27% of the time, on every taste;
3. ``near_tie``: a person inconsistent on near-ties: if |d| <= near_tie (and outside the tie
   band) the answer is a fair coin, asked twice they may answer differently;
4. ``flip_prob``: the label is finally flipped with this probability (a tie stays a tie).

With beta, tie_band and flip_prob alone this is the noisy teacher of the paper's rule, draw for
draw (`labellers.paper`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.labellers.protocol import TIE

__all__ = ["NOISE_OPTIONS", "Noise"]

NOISE_OPTIONS = ("temperature", "beta", "tie_band", "near_tie", "flip_prob")
"""The options every scored taste takes for its person model (see `Noise`)."""


@dataclass(frozen=True)
class Noise:
    """A person model (module docstring); the default answers exactly by the taste."""

    beta: float | None = None
    tie_band: float = 0.0
    near_tie: float = 0.0
    flip_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.beta is not None and not (np.isfinite(self.beta) and self.beta > 0.0):
            raise ValueError(f"beta must be a positive number, got {self.beta}")
        if not 0.0 <= self.flip_prob <= 1.0:
            raise ValueError(f"flip_prob must be in [0, 1], got {self.flip_prob}")
        if not (self.tie_band >= 0.0 and self.near_tie >= 0.0):
            raise ValueError("tie_band and near_tie must be >= 0")

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> Noise:
        """The person model of a labeller's options (``temperature`` or ``beta``, ``tie_band``,
        ``near_tie``, ``flip_prob``; absent ones are off)."""
        if options.get("temperature") is not None and options.get("beta") is not None:
            raise ValueError("give temperature or beta (= 1/temperature), not both")
        beta = options.get("beta")
        if options.get("temperature") is not None:
            temperature = float(options["temperature"])
            if not (np.isfinite(temperature) and temperature > 0.0):
                raise ValueError(f"temperature must be a positive number, got {temperature}")
            beta = 1.0 / temperature
        return cls(
            beta=None if beta is None else float(beta),
            tie_band=float(options.get("tie_band", 0.0)),
            near_tie=float(options.get("near_tie", 0.0)),
            flip_prob=float(options.get("flip_prob", 0.0)),
        )

    @property
    def noisy(self) -> bool:
        """True if the answers are random."""
        return self.beta is not None or self.near_tie > 0.0 or self.flip_prob > 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "beta": self.beta,
            "tie_band": self.tie_band,
            "near_tie": self.near_tie,
            "flip_prob": self.flip_prob,
        }

    def decide(
        self, d: np.ndarray, tie_label: np.ndarray, rng: np.random.Generator | None
    ) -> np.ndarray:
        """The labels (floats, shape of ``d``) of differences ``d`` in JNDs; ``tie_label`` is
        the taste's answer where the runs count as equal."""
        tie = np.abs(d) <= self.tie_band
        if self.noisy and rng is None:
            raise ValueError("a noisy person model needs an explicit numpy Generator rng")
        if self.beta is None:
            by_score = d > 0
        else:
            assert rng is not None
            p1 = 1.0 / (1.0 + np.exp(-self.beta * d))
            by_score = rng.random(d.shape) < p1
        if self.near_tie > 0.0:
            assert rng is not None
            coin = rng.random(d.shape) < 0.5
            by_score = np.where(np.abs(d) <= self.near_tie, coin, by_score)
        p = np.where(tie, tie_label, by_score.astype(float))
        if self.flip_prob > 0.0:
            assert rng is not None
            flip = (rng.random(d.shape) < self.flip_prob) & (p != TIE)
            p = np.where(flip, 1.0 - p, p)
        return p
