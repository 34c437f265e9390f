"""One AL experiment's configuration (`ALConfig`) and its shared data (`Problem`).

`make_problem` draws C^0, D^0, the pool and the evaluation states of Section 4;
`split_generators` is the one rule every driver (direct, graph, experiment) uses to derive the
problem's generator and one generator per strategy from a seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.metrics import EPS
from prefmpc_learner.strategies import AL_STRATEGIES, STRATEGIES, random_diagonal_theta
from prefmpc_learner.surrogate import PreferenceSurrogate
from prefmpc_mpc.theta import Theta

__all__ = [
    "ACQUISITIONS",
    "AUTO",
    "LABEL_MODELS",
    "MATRICES",
    "PENALTIES",
    "POLICIES",
    "QS_X0",
    "RECIPES",
    "RECIPE_DEFAULTS",
    "RHO_RULES",
    "TERMINALS",
    "ALConfig",
    "Problem",
    "TrajKey",
    "make_problem",
    "split_generators",
]

RECIPES = ("paper", "prefmpc")
ACQUISITIONS = ("ud", "margin", "bald", "eer", "decision")
QS_X0 = ("farthest", "uniform", "uncertain", "decision")
LABEL_MODELS = ("none", "profile", "monotone")
POLICIES = ("fit", "search")
AUTO = "auto"
"""``acquisition`` / ``qs_x0`` value meaning: the recipe's own (`RECIPE_DEFAULTS`)."""
RECIPE_DEFAULTS = {
    "paper": {"label_model": "none", "acquisition": "ud", "qs_x0": "farthest", "policy": "fit"},
    "prefmpc": {
        "label_model": "monotone",
        "acquisition": "eer",
        "qs_x0": "uncertain",
        "policy": "search",
    },
}
TERMINALS = ("dare", "learned")
RHO_RULES = ("scaled", "cv")
MATRICES = ("diagonal", "full")
PENALTIES = ("ridge", "trace")

TrajKey = tuple[str, str]
"""(controller_id, state_id) of a trajectory."""


@dataclass(frozen=True)
class ALConfig:
    """Sizes and settings of one AL experiment (defaults: the paper's Section 4).

    ``recipe`` picks how a theta is learned from the labels (`prefmpc_learner.recipes`):
    "paper" (two Adam + L-BFGS-B fits, the better on the evaluation states kept) or "prefmpc"
    (one certified convex fit of ``matrices`` "diagonal" or "full" Q, R, P with the ``penalty``
    rho ||w||^2 ("ridge") or rho (tr Q + tr R + tr P) ("trace", the paper's), rho by
    ``rho_rule``: "scaled" (``rho_scale`` times the labelled pairs' mean squared feature
    difference, or its root for the trace penalty, so rho follows the features' units) or "cv"
    (cross-validated log-likelihood over ``rho_grid`` with ``cv_folds`` folds); and a stabilizing
    MPC theta: Q and R normalized to mean eigenvalue 1 and floored at ``floor_labels / n`` for n
    labels (a scale-free lower bound that fades as labels accumulate), terminal cost from the
    DARE when ``terminal`` is "dare"). ``diagonal`` is the paper recipe's option.
    ``acquisition`` is the pool score: "ud" (the paper's U x D^k, D^k by ``diversity``),
    "margin" (U alone: the pair the fit is least sure of), "bald" (expected information gain
    under a bootstrap ensemble of ``ensemble`` fits), "eer" (expected error reduction: the
    pair whose label most lowers the expected entropy of the pool's labels) or "decision"
    (the same on the policy search's own comparisons, each theta it ran against its pick
    from every search state: the pair that most sharpens the choice it just made); "bald",
    "eer" and "decision" are prefmpc recipe only. ``bagging`` (prefmpc recipe): the MPC gets
    the mean of the ``ensemble`` bootstrap fits' normalized (Q, R, P) instead of the fit on
    all labels.
    ``qs_x0``: how query synthesis picks its state: "farthest" (eq:greedy_dist), "uniform"
    (the ablation), "uncertain" (the state and opponent of largest expected information gain
    under the bootstrap ensemble, among ``qs_x0_candidates`` uniform states; prefmpc only) or
    "decision" (as "uncertain", with the policy search's rivals as opponents too, the pair
    scored as by acquisition "decision": a duel of the published MPC with the ones it beat).
    ``label_model`` (prefmpc recipe): "profile" (the labels train a model of the answers,
    `prefmpc_learner.label_model`, with its ridge chosen from ``label_lams`` by CV; the cost is
    fitted to that model's probabilities on every simulated pair, labelled or not; the
    acquisition's probabilities and posterior (a Laplace approximation) are that model's),
    "monotone" (the same model with its output weights >= 0: it never prefers a run for being
    farther from the target at some step) or "none" (the cost is fitted to the labels, the
    acquisition asks about the cost fit).
    ``policy`` (label model only): "search" (the MPC gets the theta near the distilled fit whose
    closed loops from the first ``search_states`` pair states the label model likes best,
    `prefmpc_learner.policy_search`: ``search_rounds`` x ``search_population`` candidates on a
    clipped-LQR model, log-scales within ``search_radius``, the ``search_checked`` best and the
    fit simulated exactly; a candidate counts only if the label model prefers its runs to the
    fit's with mean probability ``search_preference``) or "fit" (the distilled fit as it is).
    ``label_model``, ``acquisition``, ``qs_x0`` and ``policy`` default to "auto", the recipe's
    own (`RECIPE_DEFAULTS`; prefmpc's measured best, see the README); ``policy`` "auto" is
    "fit" without a label model.
    """

    n_controllers: int = 10
    n_initial: int = 20
    n_pool: int = 280
    n_eval: int = 10
    iterations: int = 20
    n_k: int = 1
    horizon: int = 30
    n_steps: int = 30
    diversity: str = "Dp+d"
    strategies: tuple[str, ...] = AL_STRATEGIES
    seed: int = 0
    eps: float = EPS
    c0_log10_range: tuple[float, float] = (-2.0, 2.0)
    qs_candidates: int = 4096
    diagonal: bool = False
    reg: float = 1e-4
    adam_steps: int = 1000
    lr: float = 1e-3
    lbfgs_maxiter: int = 500
    recipe: str = "prefmpc"
    acquisition: str = AUTO
    qs_x0: str = AUTO
    qs_x0_candidates: int = 8
    rho_rule: str = "scaled"
    rho_scale: float = 3e-5
    rho_grid: tuple[float, ...] = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
    cv_folds: int = 5
    ensemble: int = 16
    terminal: str = "dare"
    floor_labels: float = 1.5
    matrices: str = "diagonal"
    penalty: str = "ridge"
    bagging: bool = True
    label_model: str = AUTO
    label_lams: tuple[float, ...] = (0.5, 5.0, 50.0, 500.0)
    policy: str = AUTO
    search_rounds: int = 8
    search_population: int = 16
    search_radius: float = 4.0
    search_checked: int = 4
    search_states: int = 64
    search_preference: float = 0.5

    def __post_init__(self) -> None:
        for name in ("label_model", "acquisition", "qs_x0", "policy"):
            if getattr(self, name) == AUTO and self.recipe in RECIPE_DEFAULTS:
                value = RECIPE_DEFAULTS[self.recipe][name]
                if value == "eer" and self.penalty != "ridge" and self.label_model == "none":
                    value = "margin"  # eer's refit step is the diagonal ridge fit's
                if name == "policy" and self.label_model == "none":
                    value = "fit"  # the search's utility is the label model's
                object.__setattr__(self, name, value)
        choices = {
            "recipe": RECIPES,
            "acquisition": ACQUISITIONS,
            "qs_x0": QS_X0,
            "label_model": LABEL_MODELS,
            "terminal": TERMINALS,
            "rho_rule": RHO_RULES,
            "matrices": MATRICES,
            "penalty": PENALTIES,
            "policy": POLICIES,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.recipe == "paper" and (
            self.acquisition in ("bald", "eer")
            or self.qs_x0 == "uncertain"
            or self.label_model != "none"
        ):
            raise ValueError(
                "bald, eer, uncertain QS and a label model need prefmpc's fit: use recipe='prefmpc'"
            )
        if self.acquisition == "eer" and self.penalty != "ridge" and self.label_model == "none":
            raise ValueError(
                "eer on the cost fit is implemented for the diagonal ridge fit (penalty='ridge')"
            )
        if "decision" in (self.acquisition, self.qs_x0) and self.policy != "search":
            raise ValueError("acquisition or qs_x0 'decision' scores pairs by the policy "
                             "search's comparisons: it needs policy='search'")  # fmt: skip
        if self.policy == "search" and self.label_model == "none":
            raise ValueError("policy='search' maximizes the label model's utility: it needs "
                             "a label model (profile or monotone)")  # fmt: skip
        if (
            min(self.search_rounds, self.search_checked) < 0
            or min(self.search_population, self.search_states) < 2
            or not self.search_radius > 0.0
        ):
            raise ValueError("search_rounds, search_checked >= 0, search_population, "
                             "search_states >= 2 and search_radius > 0 are needed")  # fmt: skip
        if not 0.5 <= self.search_preference < 1.0:
            raise ValueError("search_preference must be in [0.5, 1)")
        if self.penalty == "ridge" and self.matrices != "diagonal":
            raise ValueError("the ridge penalty is implemented for diagonal matrices only")
        object.__setattr__(self, "rho_grid", tuple(float(r) for r in self.rho_grid))
        object.__setattr__(self, "label_lams", tuple(float(r) for r in self.label_lams))
        if not self.label_lams or min(self.label_lams) <= 0.0:
            raise ValueError("label_lams needs at least one value, all positive")
        if self.floor_labels < 0.0:
            raise ValueError("floor_labels must be >= 0")
        if not self.rho_grid or min(self.rho_grid) <= 0.0 or not self.rho_scale > 0.0:
            raise ValueError("rho_grid needs at least one positive value and rho_scale > 0")
        if self.cv_folds < 2 or self.ensemble < 2 or self.qs_x0_candidates < 1:
            raise ValueError("cv_folds and ensemble must be >= 2, qs_x0_candidates >= 1")

    def surrogate(self) -> PreferenceSurrogate:
        """A fresh, unfitted surrogate with this configuration's training settings."""
        return PreferenceSurrogate(
            diagonal=self.diagonal,
            reg=self.reg,
            adam_steps=self.adam_steps,
            lr=self.lr,
            lbfgs_maxiter=self.lbfgs_maxiter,
        )


@dataclass(frozen=True, eq=False)
class Problem:
    """Data shared by every strategy of one seed: C^0, states, D^0, pool, evaluation states,
    and the plant's matrices (A, B for the stabilizing terminal cost and the check); ``plant``
    is the learner's model of the plant, on which the policy search predicts closed loops."""

    controllers: dict[str, Theta]
    states: dict[str, np.ndarray]
    initial_pairs: tuple[tuple[TrajKey, TrajKey], ...]
    pool_pairs: tuple[tuple[TrajKey, TrajKey], ...]
    eval_states: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    x0_min: np.ndarray
    x0_max: np.ndarray
    nx: int
    nu: int
    plant: Any


def make_problem(config: ALConfig, plant: Any, rng: np.random.Generator) -> Problem:
    """Draw C^0, the D^0 and pool pairs and the evaluation states (Section 4).

    C^0: `random_diagonal_theta` (log-uniform diagonals over ``config.c0_log10_range``).
    D^0 then pool: one state uniform in X0 per pair (``plant.sample_x0``) and two distinct
    controllers of C^0 uniformly. Evaluation states: uniform in X0. Four independent child
    generators of ``rng`` (controllers, states, pair controllers, evaluation states), so that
    e.g. a larger pool leaves C^0 and the evaluation states unchanged.
    """
    g_ctrl, g_state, g_pair, g_eval = rng.spawn(4)
    controllers = {
        f"c{i}": random_diagonal_theta(plant.nx, plant.nu, g_ctrl, config.c0_log10_range)
        for i in range(config.n_controllers)
    }
    n_pairs = config.n_initial + config.n_pool
    x0 = plant.sample_x0(g_state, n_pairs)
    states = {f"x{i}": np.asarray(x0[i], dtype=float) for i in range(n_pairs)}
    pairs = []
    for i in range(n_pairs):
        a, b = g_pair.choice(config.n_controllers, size=2, replace=False)
        pairs.append(((f"c{a}", f"x{i}"), (f"c{b}", f"x{i}")))
    xe = plant.sample_x0(g_eval, config.n_eval)
    eval_ids = tuple(f"e{i}" for i in range(config.n_eval))
    states.update({s: np.asarray(xe[i], dtype=float) for i, s in enumerate(eval_ids)})
    return Problem(
        controllers=controllers,
        states=states,
        initial_pairs=tuple(pairs[: config.n_initial]),
        pool_pairs=tuple(pairs[config.n_initial :]),
        eval_states=eval_ids,
        A=np.asarray(plant.A, dtype=float),
        B=np.asarray(plant.B, dtype=float),
        C=np.asarray(plant.C, dtype=float),
        x0_min=np.asarray(plant.x0_min, dtype=float),
        x0_max=np.asarray(plant.x0_max, dtype=float),
        nx=int(plant.nx),
        nu=int(plant.nu),
        plant=plant,
    )


def split_generators(
    config: ALConfig, plant: Any, rng: np.random.Generator
) -> tuple[Problem, dict[str, np.random.Generator]]:
    """The `Problem` of a run and one generator per strategy of `STRATEGIES` (by position).

    Every driver (`run_direct`, the learner node) derives its loops this way, so the same seed
    gives the same problem and the same loop whatever drives it.
    """
    g_problem, g_loops = rng.spawn(2)
    loop_rngs = dict(zip(STRATEGIES, g_loops.spawn(len(STRATEGIES)), strict=True))
    return make_problem(config, plant, g_problem), loop_rngs
