"""`ScoredTaste`: a taste defined by a per-run score (lower is better) and a stated tie rule.

A scored taste computes, for a batch of runs given as arrays, its ``score`` (what the
measurement averages and the ceiling minimizes) and optionally a ``tie_break`` (a second score
that decides between runs of equal score, lower is better). It compares two runs by the
difference of their scores in just noticeable differences (its `Scale`) through its person
model (`noise.Noise`, exact by default). Its tie rule (``exact_tie``) says what equal runs get:
"tie" (the label 0.5) or "first" (the paper's rule: the first run wins an exact tie).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, overload

import numpy as np

from prefmpc_learner.labellers.noise import Noise
from prefmpc_learner.labellers.protocol import FIRST, SECOND, TIE, Band
from prefmpc_learner.trajectory import Trajectory

__all__ = ["RELATIVE", "STEP", "Scale", "ScoredTaste", "by_class", "stack"]


@dataclass(frozen=True)
class Scale:
    """What one just noticeable difference (JND) of a taste's score is.

    ``kind`` "additive": ``unit`` score units (1 step of a settling time); "relative": a ratio
    of 1 + ``unit`` between the scores (0.1: a cost 10% higher), for positive scores such as
    quadratic costs, whose size depends on the plant's units but whose ratios do not.
    """

    kind: Literal["additive", "relative"]
    unit: float

    def difference(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """second - first in JNDs (positive: the first run is better)."""
        first = np.asarray(first, dtype=float)
        second = np.asarray(second, dtype=float)
        if self.kind == "additive":
            return (second - first) / self.unit
        tiny = np.finfo(float).tiny
        log_ratio = np.log(np.maximum(second, tiny)) - np.log(np.maximum(first, tiny))
        return log_ratio / np.log1p(self.unit)

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "unit": self.unit}


STEP = Scale("additive", 1.0)
"""One step of a settling time."""
RELATIVE = Scale("relative", 0.1)
"""A score 10% higher."""


def stack(trajs: Sequence[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
    """States (B, N+1, nx) and inputs (B, N, nu) of runs of one length."""
    return np.stack([t.x for t in trajs]), np.stack([t.u for t in trajs])


def by_class(class_first: np.ndarray, class_second: np.ndarray, within: np.ndarray) -> np.ndarray:
    """The difference of a lexicographic taste: ``within`` (JNDs) between runs of one class,
    +inf where the first run's class is the better (lower) one, -inf where it is the worse: a
    class that always wins, whatever the person model (only a flip can reverse it)."""
    first_better = np.where(class_first < class_second, np.inf, -np.inf)
    return np.where(class_first == class_second, within, first_better)


class ScoredTaste:
    """Base of the tastes defined by a score (module docstring).

    A subclass sets ``name``, ``summary``, ``scale`` and ``exact_tie`` and implements
    `score_arrays` (and `tie_break_arrays` if it has one); its ``held_out`` marks it as kept
    out of every design decision of the learner.
    """

    name: ClassVar[str]
    summary: ClassVar[str]
    held_out: ClassVar[bool] = False
    scale: ClassVar[Scale] = STEP
    exact_tie: ClassVar[Literal["first", "tie"]] = "tie"

    def __init__(self, noise: Noise | None = None, rng: np.random.Generator | None = None):
        self.noise = Noise() if noise is None else noise
        if self.noise.noisy and rng is None:
            raise ValueError(
                f"labeller {self.name!r}: a noisy person model needs a numpy Generator rng"
            )
        self.rng = rng

    @property
    def noisy(self) -> bool:
        """True if the answers are random (the person model draws)."""
        return self.noise.noisy

    # ---- what a subclass defines --------------------------------------------------------
    def score_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The score (B,) of runs with states ``x`` (B, N+1, nx) and inputs ``u`` (B, N, nu)."""
        raise NotImplementedError

    def tie_break_arrays(self, x: np.ndarray, u: np.ndarray) -> np.ndarray | None:
        """The second score (B,) that decides between equal scores, or None."""
        return None

    def options(self) -> dict[str, Any]:
        """The taste's own parameters, for `describe`."""
        return {}

    def band(self) -> Band | None:
        """The settling band the taste reads, or None."""
        return None

    # ---- the protocol -------------------------------------------------------------------
    def keys(self, trajs: Sequence[Trajectory]) -> tuple[np.ndarray, np.ndarray | None]:
        """(score, tie_break) of runs, each (B,)."""
        x, u = stack(trajs)
        return self.score_arrays(x, u), self.tie_break_arrays(x, u)

    @overload
    def score(self, runs: Trajectory) -> float: ...
    @overload
    def score(self, runs: Sequence[Trajectory]) -> np.ndarray: ...
    def score(self, runs: Trajectory | Sequence[Trajectory]) -> float | np.ndarray:
        """The score of one run (a float) or of a sequence of runs (B,); lower is better."""
        if isinstance(runs, Trajectory):
            return float(self.keys([runs])[0][0])
        return np.asarray(self.keys(runs)[0], dtype=float)

    def difference(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """The score difference in JNDs (positive: the first run is better)."""
        return self.scale.difference(first, second)

    def compare_keys(
        self,
        score_first: np.ndarray,
        tie_first: np.ndarray | None,
        score_second: np.ndarray,
        tie_second: np.ndarray | None,
    ) -> np.ndarray:
        """Labels of precomputed keys (arrays of one shape), through the person model."""
        d = self.difference(score_first, score_second)
        if tie_first is None or tie_second is None:
            tie_label = np.full(np.shape(d), FIRST if self.exact_tie == "first" else TIE)
        else:
            a, b = np.asarray(tie_first), np.asarray(tie_second)
            if self.exact_tie == "first":
                tie_label = np.where(a <= b, FIRST, SECOND)
            else:
                tie_label = np.where(a < b, FIRST, np.where(a > b, SECOND, TIE))
        return self.noise.decide(np.asarray(d, dtype=float), tie_label, self.rng)

    def compare(self, first: Trajectory, second: Trajectory) -> float:
        """1.0 if ``first`` is preferred, 0.0 if ``second`` is, 0.5 for a tie."""
        s1, t1 = self.keys([first])
        s2, t2 = self.keys([second])
        return float(self.compare_keys(s1, t1, s2, t2)[0])

    __call__ = compare

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "summary": self.summary,
            "band": self.band(),
            "held_out": self.held_out,
            "scale": self.scale.as_dict(),
            "exact_tie": self.exact_tie,
            "options": self.options(),
            "noise": self.noise.as_dict(),
        }
