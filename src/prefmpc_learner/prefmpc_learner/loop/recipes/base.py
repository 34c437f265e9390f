"""`Recipe`: how an AL iteration turns the loop's labels into candidate thetas, and which
candidate it keeps. Built from the run's `ALConfig`; its fits and scores read the loop's
dataset (`ALLoop.dataset`, `profile_differences`) and its random streams."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.config.al_config import ALConfig

if TYPE_CHECKING:
    from prefmpc_learner.fit.candidate import Candidate
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["Recipe"]


class Recipe:
    def __init__(self, config: ALConfig) -> None:
        self.config = config

    def candidates(self, loop: ALLoop, k: int, searches: int = 1) -> dict[str, Candidate]:
        """The fits of iteration k, by start name (``searches``: how many chained policy
        searches a recipe with one runs, `strategies.full`)."""
        raise NotImplementedError

    def choose(self, scores: dict[str, tuple[np.ndarray, np.ndarray]]) -> str:
        """The start name kept among the candidates, given each one's settling times and max
        |u| on the evaluation states (in `candidates`' order). Default: the only one."""
        (only,) = scores
        return only

    def prime(self, loop: ALLoop) -> None:
        """What a fit on every label at once needs first (`strategies.full`); nothing here."""
