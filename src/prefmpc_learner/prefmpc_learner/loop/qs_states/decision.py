"""A duel of the published MPC with the thetas the policy search preferred it to: as
"uncertain", with the search's rivals of theta^{k-1} as opponents too ("<controller>/rival<j>",
simulated for the query, never in C^k), the pair scored by the expected entropy of the search's
comparisons after the answer (`LabelModel.expected_pool_entropy` on `Candidate.decision`).
Needs the policy search."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prefmpc_learner.loop.qs_states.uncertain import Uncertain

if TYPE_CHECKING:
    from prefmpc_learner.loop.al_loop import ALLoop
    from prefmpc_learner.loop.problem import TrajKey

__all__ = ["Decision"]


class Decision(Uncertain):
    needs_posterior = False

    def extra_opponents(self, loop: ALLoop, current: str) -> list[str]:
        assert loop.current is not None  # QS synthesizes after the first fit
        rivals = {f"{current}/rival{j}": th for j, th in enumerate(loop.current.rivals)}
        loop.rivals.update(rivals)
        return list(rivals)

    def best(self, loop: ALLoop, pairs: list[tuple[TrajKey, TrajKey]]) -> int:
        model = loop.current
        assert model is not None  # QS synthesizes after the first fit
        assert model.label_model is not None  # the policy search's
        score = model.label_model.expected_pool_entropy(
            loop.profile_differences(pairs), model.decision
        )
        return int(np.argmin(score))
