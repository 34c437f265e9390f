"""What the ask/tell AL loop asks for and reports: requests, tasks, iteration records, results."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from prefmpc_learner.loop.problem import TrajKey
from prefmpc_mpc.theta import Theta

__all__ = [
    "ALResult",
    "IterationRecord",
    "LabelRequest",
    "LabelTask",
    "SimTask",
    "SimulateRequest",
    "Withdrawal",
]


@dataclass(frozen=True, eq=False)
class SimTask:
    """Simulate ``n_steps`` from ``x0`` under the MPC with ``theta``; answer under ``key``."""

    key: TrajKey
    theta: Theta
    x0: np.ndarray
    iteration: int
    """The AL iteration k whose learned theta this is; -1 for a C^0 controller."""
    n_steps: int


@dataclass(frozen=True, eq=False)
class SimulateRequest:
    tasks: tuple[SimTask, ...]


@dataclass(frozen=True)
class LabelTask:
    """Label Pi(first, second): 1 if trajectory ``first`` is preferred."""

    pair_id: int
    first: TrajKey
    second: TrajKey


@dataclass(frozen=True)
class LabelRequest:
    tasks: tuple[LabelTask, ...]


@dataclass(frozen=True, eq=False)
class IterationRecord:
    """One AL iteration's outcome (iteration 0: theta^0 trained on the initial dataset).

    ``fit`` describes how theta was fitted (recipe, rho, optimality gap, ...), ``stability``
    the check of its MPC (`prefmpc_mpc.stability.check_theta`). ``eval_settling`` is reported
    for every recipe; only the paper's uses it to choose.
    """

    iteration: int
    n_labels: int
    loss: float
    pair_ids: tuple[int, ...]
    eval_settling: np.ndarray
    eval_max_u: np.ndarray
    theta: Theta
    controller_id: str
    start: str
    candidate_max_settling: dict[str, int]
    fit: dict[str, Any] = field(default_factory=dict)
    stability: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "iteration": self.iteration,
            "n_labels": self.n_labels,
            "loss": self.loss,
            "pair_ids": list(self.pair_ids),
            "eval_settling": self.eval_settling.tolist(),
            "eval_max_u": self.eval_max_u.tolist(),
            "theta": self.theta.to_dict(),
            "controller_id": self.controller_id,
            "start": self.start,
            "candidate_max_settling": dict(self.candidate_max_settling),
            "fit": dict(self.fit),
            "stability": dict(self.stability),
        }


@dataclass(frozen=True)
class Withdrawal:
    """A label taken back: its pair, the label it had, the label round it is asked again in."""

    pair_id: int
    label: float
    round: int


@dataclass(eq=False)
class ALResult:
    """History and dataset of one finished loop."""

    name: str
    strategy: str
    history: list[IterationRecord]
    pairs: list[tuple[TrajKey, TrajKey]]
    labels: dict[int, float]
    controllers: dict[str, Theta] = field(default_factory=dict)
    withdrawals: list[Withdrawal] = field(default_factory=list)

    @property
    def final(self) -> IterationRecord:
        return self.history[-1]
