"""Expected error reduction whose target is the policy search's own choice: the expected
entropy of its comparisons (each theta it ran against its pick, from every search state,
`Candidate.decision`) after the answer; the pair that most sharpens the choice it just made.
Needs the policy search (``policy`` "search")."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.loop.acquisitions.eer import ExpectedErrorReduction

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["Decision"]


class Decision(ExpectedErrorReduction):
    def target(self, loop: ALLoop) -> np.ndarray | None:
        assert loop.current is not None  # pool scores come after the first fit
        return loop.current.decision
