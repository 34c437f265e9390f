"""`ALConfig` as settings: the learner's parameters, `prefmpc run`'s and `prefmpc experiment`'s
flags, the launch file's arguments, all derived from the groups' fields (flat names).

A field added to a group of ALConfig is a parameter and a flag at once; its description here
(without one it is described by its name) and, for a public flag name other than the field's,
FLAGS.
"""

from __future__ import annotations

from prefmpc_common.config import settings
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.registries import ACQUISITIONS, QS_STATES, RECIPES, STRATEGIES

DESCRIPTIONS = {
    "n_controllers": "|C^0|: random diagonal controllers",
    "n_initial": "|D^0|: labelled pairs before the first iteration",
    "n_pool": "unlabelled pool pairs",
    "n_eval": "evaluation states",
    "iterations": "AL iterations M",
    "n_k": "pairs labelled per iteration (n_k; 0: none after D^0, every iteration still refits "
    "and searches)",
    "horizon": "MPC prediction horizon N [steps]",
    "n_steps": "closed-loop steps of every episode",
    "diversity": "D^k of the acquisition: Dp+d, Dp, d, Dp*d or 1",
    "seed": "seed of the whole run",
    "eps": "settling band |y| <= eps [output units]",
    "c0_log10_range": "log10 range of C^0's diagonal entries",
    "qs_candidates": "query synthesis: candidate states drawn for the farthest-point choice",
    "diagonal": "paper recipe: learn diagonal Q, R, P",
    "reg": "paper recipe: penalty weight on the factors",
    "adam_steps": "paper recipe: Adam steps per fit",
    "lr": "paper recipe: Adam learning rate",
    "lbfgs_maxiter": "paper recipe: L-BFGS-B iterations",
    "recipe": f"how theta is learned: {RECIPES.help()}; or package.module:Recipe",
    "acquisition": "pool score: auto (the recipe's: paper ud, prefmpc eer), "
    f"{ACQUISITIONS.help()}; or package.module:Acquisition. bald, eer, decision are prefmpc "
    "only, decision needs the policy search; computed on the label model when there is one",
    "qs_x0": "query-synthesis state: auto (the recipe's: paper farthest, prefmpc uncertain), "
    f"{QS_STATES.help()}; or package.module:StateRule. uncertain is prefmpc only, decision "
    "needs the policy search",
    "qs_x0_candidates": "uncertain QS: uniform states tried",
    "rho_rule": "prefmpc recipe: the penalty weight rho, scaled (rho_scale x the features' mean "
    "square) or cv (cross-validated log-likelihood of the labels)",
    "rho_scale": "prefmpc recipe: rho / mean squared feature difference (rho_rule scaled)",
    "rho_grid": "prefmpc recipe: penalty weights chosen from by cross-validation (rho_rule cv)",
    "cv_folds": "prefmpc recipe: cross-validation folds",
    "ensemble": "prefmpc recipe: bootstrap fits of the ensemble (bald, uncertain QS, bagging)",
    "terminal": "prefmpc recipe: terminal cost, dare or learned",
    "floor_labels": "prefmpc recipe: eigenvalue floor of Q, R is this over the labels",
    "matrices": "prefmpc recipe: diagonal or full matrices",
    "penalty": "prefmpc recipe: ridge or trace penalty",
    "bagging": "prefmpc recipe: the MPC gets the mean of the bootstrap ensemble's normalized fits",
    "label_model": "model of the answers the cost is distilled from: auto (the recipe's: paper "
    "none, prefmpc monotone), monotone (profile with non-negative output weights), profile "
    "(logistic on the runs' log output and input energy per step), components (monotone, "
    "each output and input, the input rate and overshoot too, the view chosen by CV), either "
    "(monotone or the quadratic cost itself, whichever predicts held-out answers better by CV) "
    "or none (the cost is fitted to the labels)",
    "label_lams": "prefmpc recipe: ridge weights of the label model, chosen from by CV",
    "policy": "the MPC's theta: auto (the recipe's: search with a label model, else fit), search "
    "(the theta near the fit whose closed loops the label model likes best) or fit",
    "search_rounds": "policy search: rounds of the cross-entropy method",
    "search_population": "policy search: candidates per round",
    "search_radius": "policy search: largest |log| scale of a Q or R weight against the fit",
    "search_checked": "policy search: best candidates simulated exactly (with the fit)",
    "search_states": "policy search: pair states (the first) the closed loops start from",
    "search_preference": "policy search: a candidate counts only if the label model prefers "
    "its runs to the fit's with this mean probability",
    "search_anchors": "policy search: the C^0 controllers compete with its candidates, so the "
    "published MPC is never one the label model likes less than all of them",
    "final_check": "answers after the last iteration: the learned MPC against the C^0 member "
    "the answers favour, from this many new states; the learned MPC is published unless it "
    "loses more than half (0: no final check)",
    "prefbo_candidates": "preference BO: new uniform points among which EUBO picks a query",
}
FLAGS = {
    "n_controllers": "controllers",
    "n_initial": "initial_size",
    "n_pool": "pool_size",
    "n_eval": "eval_states",
    "n_k": "batch",
    "n_steps": "steps",
}
"""Flag names (``--controllers``) of the fields whose names read worse on a command line."""

AL_SETTINGS = settings(ALConfig, DESCRIPTIONS, skip=("strategies",))
"""Every ALConfig field but ``strategies`` (the learner runs one strategy: its ``strategy``)."""
GRAPH_STRATEGIES = STRATEGIES.names(untagged="reference")
"""The strategies a graph run can take (``full`` labels every pair: an experiment's reference)."""
DEFAULT_STRATEGY = "pool"
"""The learner's ``strategy`` when none is given."""
