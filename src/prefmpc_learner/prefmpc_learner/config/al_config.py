"""`ALConfig`: the settings of one AL run, in frozen groups by concern.

Groups: `SizesConfig` (the problem's sizes and the run's seed, strategies, settling band and
C^0 range), `FitConfig` (how a theta is learned from the labels: the recipe and its fits),
`QueryConfig` (how pairs are chosen: the pool score and the query-synthesis state),
`SearchConfig` (the policy search that picks the published theta), `PeerConfig` (the peers).
Every field keeps one flat name across the groups: ``config.sizes.n_steps`` is the ROS
parameter, the YAML key and the flag ``--steps`` of the same name as before the groups
(`prefmpc_learner.config.settings`). `ALConfig.flat` builds a configuration from flat names,
`ALConfig.replace` changes some, `ALConfig.to_flat` gives them all back.

A leaf: names of the strategies, scores and recipes are checked against the registries' tables
(`prefmpc_learner.registries`, names only); nothing of the loop or the fits is imported.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from prefmpc_common.config import construct, flat_fields
from prefmpc_learner.metrics import EPS
from prefmpc_learner.registries import ACQUISITIONS, QS_STATES, RECIPES, STRATEGIES

__all__ = [
    "AUTO",
    "LABEL_MODELS",
    "LEGACY_ORDER",
    "MATRICES",
    "PENALTIES",
    "POLICIES",
    "RECIPE_DEFAULTS",
    "RHO_RULES",
    "TERMINALS",
    "ALConfig",
    "FitConfig",
    "PeerConfig",
    "QueryConfig",
    "SearchConfig",
    "SizesConfig",
]

LABEL_MODELS = ("none", "profile", "monotone", "components", "either")
POLICIES = ("fit", "search")
TERMINALS = ("dare", "learned")
RHO_RULES = ("scaled", "cv")
MATRICES = ("diagonal", "full")
PENALTIES = ("ridge", "trace")
AUTO = "auto"
"""``acquisition`` / ``qs_x0`` / ``label_model`` / ``policy`` value meaning: the recipe's own
(`RECIPE_DEFAULTS`)."""
RECIPE_DEFAULTS = {
    "paper": {"label_model": "none", "acquisition": "ud", "qs_x0": "farthest", "policy": "fit"},
    "prefmpc": {
        "label_model": "monotone",
        "acquisition": "eer",
        "qs_x0": "uncertain",
        "policy": "search",
    },
}
"""What "auto" means under each recipe (prefmpc's: the measured best, see the docs)."""


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")


@dataclass(frozen=True)
class SizesConfig:
    """The problem's sizes (Section 4 of the paper by default) and the run's seed, strategies,
    settling band ``eps`` and the log10 range of C^0's diagonal weights. ``final_check``: the
    answers spent after the last iteration on the final check (`ALLoop.final_check`; 0: none)."""

    n_controllers: int = 10
    n_initial: int = 20
    n_pool: int = 280
    n_eval: int = 10
    iterations: int = 20
    n_k: int = 1
    horizon: int = 30
    n_steps: int = 30
    strategies: tuple[str, ...] = ("random", "pool", "qs", "full")
    seed: int = 0
    eps: float = EPS
    c0_log10_range: tuple[float, float] = (-2.0, 2.0)
    final_check: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "strategies", tuple(self.strategies))
        for s in self.strategies:
            STRATEGIES.check(s)
        if self.final_check < 0:
            raise ValueError(f"final_check must be >= 0, got {self.final_check}")

    @property
    def label_budget(self) -> int:
        """The labels of an AL run: D^0's, ``n_k`` per iteration and the final check's (a
        peer's budget too)."""
        return self.n_initial + self.iterations * self.n_k + self.final_check


@dataclass(frozen=True)
class FitConfig:
    """How a theta is learned from the labels.

    ``recipe`` (`prefmpc_learner.loop.recipes`): "paper" (two Adam + L-BFGS-B fits of
    ``diagonal`` or full factors with penalty ``reg``, ``adam_steps`` at rate ``lr``, then
    ``lbfgs_maxiter`` iterations; the better on the evaluation states kept) or "prefmpc" (one
    certified convex fit of ``matrices`` "diagonal" or "full" Q, R, P with the ``penalty``
    rho ||w||^2 ("ridge") or rho (tr Q + tr R + tr P) ("trace", the paper's), rho by
    ``rho_rule``: "scaled" (``rho_scale`` times the labelled pairs' mean squared feature
    difference, or its root for the trace penalty) or "cv" (cross-validated log-likelihood
    over ``rho_grid`` with ``cv_folds`` folds); the MPC gets a stabilizing theta: Q and R
    normalized to mean eigenvalue 1 and floored at ``floor_labels / n`` for n labels, the
    terminal cost from the DARE when ``terminal`` is "dare"). ``bagging``: the MPC gets the
    mean of the ``ensemble`` bootstrap fits' normalized (Q, R, P).
    ``label_model`` (prefmpc recipe): "profile" (the labels train a model of the answers,
    `prefmpc_learner.fit.label_model`, its ridge chosen from ``label_lams`` by CV; the cost is
    distilled from that model's probabilities on every simulated pair), "monotone" (the same
    with its output weights >= 0), "components" (monotone, and able to tell each output and
    input, the input's rate and overshoot apart, `fit.features`, the view chosen by CV),
    "either" (the monotone model or the quadratic cost itself, whichever predicts the held-out
    answers better by the CV log-likelihood: a taste that is a quadratic cost of the states
    and inputs is the paper's sigma, which no profile model expresses as well) or "none" (the
    cost is fitted to the labels); "auto" is the recipe's own (`RECIPE_DEFAULTS`).
    """

    recipe: str = "prefmpc"
    diagonal: bool = False
    reg: float = 1e-4
    adam_steps: int = 1000
    lr: float = 1e-3
    lbfgs_maxiter: int = 500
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

    def __post_init__(self) -> None:
        RECIPES.check(self.recipe)
        _choice("terminal", self.terminal, TERMINALS)
        _choice("rho_rule", self.rho_rule, RHO_RULES)
        _choice("matrices", self.matrices, MATRICES)
        _choice("penalty", self.penalty, PENALTIES)
        if self.label_model != AUTO:
            _choice("label_model", self.label_model, LABEL_MODELS)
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
        if self.cv_folds < 2 or self.ensemble < 2:
            raise ValueError("cv_folds and ensemble must be >= 2")


@dataclass(frozen=True)
class QueryConfig:
    """How an AL strategy chooses what to ask.

    ``acquisition``, the pool score (`prefmpc_learner.loop.acquisitions`): "ud" (the paper's
    U x D^k, D^k by ``diversity``), "margin" (U alone), "bald" (expected information gain
    under a bootstrap ensemble or the label model's posterior), "eer" (expected error
    reduction) or "decision" (the same on the policy search's own comparisons); ``qs_x0``, the
    query-synthesis state (`prefmpc_learner.loop.qs_states`): "farthest" (eq:greedy_dist among
    ``qs_candidates`` uniform states and the box corners), "uniform", "uncertain" (the state
    and opponent of largest expected information gain among ``qs_x0_candidates`` uniform
    states) or "decision" (as uncertain, the search's rivals as opponents too, scored like
    acquisition "decision"); "auto" is the recipe's own (`RECIPE_DEFAULTS`).
    """

    diversity: str = "Dp+d"
    qs_candidates: int = 4096
    acquisition: str = AUTO
    qs_x0: str = AUTO
    qs_x0_candidates: int = 8

    def __post_init__(self) -> None:
        if self.acquisition != AUTO:
            ACQUISITIONS.check(self.acquisition)
        if self.qs_x0 != AUTO:
            QS_STATES.check(self.qs_x0)
        if self.qs_x0_candidates < 1:
            raise ValueError("qs_x0_candidates must be >= 1")


@dataclass(frozen=True)
class SearchConfig:
    """The published theta (label model only): ``policy`` "search" (the theta near the
    distilled fit whose closed loops from the first ``search_states`` pair states the label
    model likes best, `prefmpc_learner.fit.policy_search`: ``search_rounds`` x
    ``search_population`` candidates on a clipped-LQR model, log-scales within
    ``search_radius``, the ``search_checked`` best and the fit simulated exactly; a candidate
    counts only if the label model prefers its runs to the fit's with mean probability
    ``search_preference``; with ``search_anchors`` the C^0 controllers compete too) or "fit"
    (the distilled fit as it is); "auto": search with a label model, else fit."""

    policy: str = AUTO
    search_rounds: int = 8
    search_population: int = 16
    search_radius: float = 4.0
    search_checked: int = 4
    search_states: int = 64
    search_preference: float = 0.5
    search_anchors: bool = False

    def __post_init__(self) -> None:
        if self.policy != AUTO:
            _choice("policy", self.policy, POLICIES)
        if (
            min(self.search_rounds, self.search_checked) < 0
            or min(self.search_population, self.search_states) < 2
            or not self.search_radius > 0.0
        ):
            raise ValueError("search_rounds, search_checked >= 0, search_population, "
                             "search_states >= 2 and search_radius > 0 are needed")  # fmt: skip
        if not 0.5 <= self.search_preference < 1.0:
            raise ValueError("search_preference must be in [0.5, 1)")


@dataclass(frozen=True)
class PeerConfig:
    """The peers (GLISp, preference BO; `prefmpc_learner.peers`), which search C^0's box of
    log10 weights (``SizesConfig.c0_log10_range``) with the label budget of the AL runs:
    ``prefbo_candidates`` new uniform points among which preference BO's EUBO picks, besides
    the points already run."""

    prefbo_candidates: int = 256

    def __post_init__(self) -> None:
        if self.prefbo_candidates < 1:
            raise ValueError("prefbo_candidates must be >= 1")


LEGACY_ORDER = (
    "n_controllers", "n_initial", "n_pool", "n_eval", "iterations", "n_k", "horizon",
    "n_steps", "diversity", "strategies", "seed", "eps", "c0_log10_range", "qs_candidates",
    "diagonal", "reg", "adam_steps", "lr", "lbfgs_maxiter", "recipe", "acquisition", "qs_x0",
    "qs_x0_candidates", "rho_rule", "rho_scale", "rho_grid", "cv_folds", "ensemble",
    "terminal", "floor_labels", "matrices", "penalty", "bagging", "label_model", "label_lams",
    "policy", "search_rounds", "search_population", "search_radius", "search_checked",
    "search_states", "search_preference",
)  # fmt: skip
"""The order of the flat names before the groups: `ALConfig.to_flat` (results.json,
summary.json) lists them in it, so files written before and after compare line by line; names
added since follow in their groups' order."""


@dataclass(frozen=True)
class ALConfig:
    """The settings of one AL run, by group (each group's docstring says what its fields do).

    Resolves "auto" (``label_model``, ``acquisition``, ``qs_x0``, ``policy``) to the recipe's
    own and checks the settings that span groups.
    """

    sizes: SizesConfig = field(default_factory=SizesConfig)
    fit: FitConfig = field(default_factory=FitConfig)
    query: QueryConfig = field(default_factory=QueryConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    peers: PeerConfig = field(default_factory=PeerConfig)

    def __post_init__(self) -> None:
        fit, query, search = self.fit, self.query, self.search
        defaults = RECIPE_DEFAULTS.get(fit.recipe, {})
        if fit.label_model == AUTO:
            fit = dataclasses.replace(fit, label_model=defaults.get("label_model", "none"))
        if query.acquisition == AUTO:
            value = defaults.get("acquisition", "ud")
            if value == "eer" and fit.penalty != "ridge" and fit.label_model == "none":
                value = "margin"  # eer's refit step is the diagonal ridge fit's
            query = dataclasses.replace(query, acquisition=value)
        if query.qs_x0 == AUTO:
            query = dataclasses.replace(query, qs_x0=defaults.get("qs_x0", "farthest"))
        if search.policy == AUTO:
            value = defaults.get("policy", "fit")
            if fit.label_model == "none":
                value = "fit"  # the search's utility is the label model's
            search = dataclasses.replace(search, policy=value)
        object.__setattr__(self, "fit", fit)
        object.__setattr__(self, "query", query)
        object.__setattr__(self, "search", search)
        if fit.recipe == "paper" and (
            query.acquisition in ("bald", "eer")
            or query.qs_x0 == "uncertain"
            or fit.label_model != "none"
        ):
            raise ValueError(
                "bald, eer, uncertain QS and a label model need prefmpc's fit: use recipe='prefmpc'"
            )
        if query.acquisition == "eer" and fit.penalty != "ridge" and fit.label_model == "none":
            raise ValueError(
                "eer on the cost fit is implemented for the diagonal ridge fit (penalty='ridge')"
            )
        if "decision" in (query.acquisition, query.qs_x0) and search.policy != "search":
            raise ValueError("acquisition or qs_x0 'decision' scores pairs by the policy "
                             "search's comparisons: it needs policy='search'")  # fmt: skip
        if search.policy == "search" and fit.label_model == "none":
            raise ValueError("policy='search' maximizes the label model's utility: it needs "
                             "a label model (profile or monotone)")  # fmt: skip

    @classmethod
    def flat(cls, **values: Any) -> ALConfig:
        """An ALConfig from flat setting names (``ALConfig.flat(iterations=5, recipe="paper")``),
        each given to its group; the others keep their defaults."""
        return construct(cls, values)

    def replace(self, **values: Any) -> ALConfig:
        """This configuration with the flat settings ``values`` changed ("auto" fields keep
        their resolved values unless given)."""
        return construct(type(self), {**self.to_flat(), **values})

    def to_flat(self) -> dict[str, Any]:
        """Every setting by its flat name, in `LEGACY_ORDER` and then the groups' order."""
        values = flat_fields(self)
        order = [n for n in LEGACY_ORDER if n in values]
        order += [n for n in values if n not in LEGACY_ORDER]
        return {n: values[n] for n in order}
