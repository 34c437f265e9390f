"""prefmpc's recipe: one certified fit (`fit_prefmpc`), with its label model distilled on the
labelled pairs and the unlabelled pool (which query synthesis then simulates too); with
``policy="search"`` the theta near it, or theta^{k-1}, that the label model prefers
(`fit.policy_search`, on the learner's own model of the plant from the first
``search_states`` pair states, its own stream of the loop's generator). Where the answers are
better told by the quadratic cost itself (``label_model="either"``) that cost is the MPC's,
as in the paper: its MPC already minimizes it, so there is nothing to search. The evaluation states
are simulated for the record only: nothing but the labels decides."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

from prefmpc_learner.fit.policy_search import refine
from prefmpc_learner.fit.prefmpc_fit import fit_prefmpc
from prefmpc_learner.loop.recipes.base import Recipe

if TYPE_CHECKING:
    from prefmpc_learner.fit.candidate import Candidate
    from prefmpc_learner.loop.al_loop import ALLoop

__all__ = ["PrefmpcRecipe"]


class PrefmpcRecipe(Recipe):
    def candidates(self, loop: ALLoop, k: int, searches: int = 1) -> dict[str, Candidate]:
        cfg, problem = self.config, loop.problem
        fT, fS, y = loop.dataset()
        extra: dict[str, Any] = {"posterior": loop.needs_posterior}
        if cfg.fit.label_model != "none":  # the label model's posterior is its own
            rest = [i for i in loop.pool_ids if i not in loop.labels]
            unlabelled = None
            if rest:
                pairs = [loop.pairs[i] for i in rest]
                unlabelled = (*loop.features(rest), loop.profile_differences(pairs))
            labelled = [loop.pairs[i] for i in sorted(loop.labels)]
            extra.update(profiles=loop.profile_differences(labelled), unlabelled=unlabelled)
        fit = fit_prefmpc(cfg.fit, fT, fS, y, problem.A, problem.B, layout=loop.layout,
                          rng=loop.posterior_rng, **extra)  # fmt: skip
        if cfg.search.policy == "search" and fit.label_model is not None:
            incumbent = None if loop.current is None else loop.current.theta
            anchors = tuple(problem.controllers.values()) if cfg.search.search_anchors else ()
            for _ in range(searches):
                fit_k = refine(fit, cfg, loop.search_runs, loop.search_rng, incumbent, anchors)
                incumbent = fit_k.theta
            fit = replace(fit_k, fit={**fit_k.fit, "search_runs": searches})
        return {"fit": fit}
