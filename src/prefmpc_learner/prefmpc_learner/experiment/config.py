"""What an experiment runs: `ExperimentConfig`, its runs, and the parsers of its options."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from prefmpc_common.registry import Registry, is_import_path
from prefmpc_learner.config.al_config import RECIPE_DEFAULTS, ALConfig
from prefmpc_learner.jsonio import jsonable
from prefmpc_learner.labellers.calls import DEFAULT_TIMEOUT
from prefmpc_learner.loop.distances import DIVERSITY_VARIANTS
from prefmpc_learner.registries import LABELLERS, RECIPES, STRATEGIES, is_peer

__all__ = [
    "AXES",
    "BEST_C0",
    "DEFAULT_DIVERSITY",
    "ExperimentConfig",
    "Run",
    "parse_floats",
    "parse_list",
    "parse_seeds",
]

BEST_C0 = "best_c0"
"""Name of the best C^0 controller beside the runs of a seed."""
DEFAULT_DIVERSITY = "Dp+d"
"""The D^k variant of the run named plain "pool" (the paper's recommendation)."""
AXES = ("seeds", "recipes", "strategies", "diversity", "flip_probs", "oracles", "runs")
"""The keys of `ExperimentConfig.to_dict` that list a sweep's seeds and runs: a loop's result
depends on its seed, its `Run` and the other keys (`ExperimentConfig.settings`) only."""


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from "0-9" (inclusive range), "0,3,5", "2" or a mix ("0-3,7"); sorted, unique."""
    seeds: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"bad seed spec {part!r}: use N, N-M or a comma list") from None
        if a < 0 or b < a:
            raise ValueError(f"bad seed range {part!r}: need 0 <= N <= M")
        seeds.update(range(a, b + 1))
    if not seeds:
        raise ValueError(f"no seeds in {text!r}")
    return tuple(sorted(seeds))


def parse_list(text: str, allowed: Sequence[str] | Registry, what: str) -> tuple[str, ...]:
    """Comma list of names from ``allowed`` (a registry also takes import paths), in the given
    order, duplicates dropped."""
    names = [p.strip() for p in str(text).split(",") if p.strip()]
    if isinstance(allowed, Registry):
        known = [n for n in names if n in allowed or is_import_path(n)]
        choices = allowed.names()
    else:
        known, choices = [n for n in names if n in allowed], tuple(allowed)
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise ValueError(f"bad {what} {bad or text!r}: choose from {', '.join(choices)}")
    return tuple(dict.fromkeys(names))


def parse_floats(text: str, what: str, low: float = 0.0, high: float = 1.0) -> tuple[float, ...]:
    """Comma list of numbers in [low, high], in the given order, duplicates dropped."""
    try:
        values = [float(p) for p in str(text).split(",") if p.strip()]
    except ValueError:
        raise ValueError(f"bad {what} {text!r}: a comma list of numbers") from None
    if not values or any(not low <= v <= high for v in values):
        raise ValueError(f"bad {what} {text!r}: numbers in [{low}, {high}]")
    return tuple(dict.fromkeys(values))


class Run(NamedTuple):
    """One AL run of a seed: its name and what makes it."""

    name: str
    recipe: str | None  # None for a peer, which learns no objective
    strategy: str
    diversity: str
    flip_prob: float
    oracle: str = "paper"

    def al(self, base: ALConfig) -> ALConfig:
        """``base`` for this run; the paper's runs keep the paper's acquisition and QS state
        (the options of ``base`` are prefmpc's); a peer's keeps ``base``'s recipe (unused)."""
        paper: dict[str, Any] = RECIPE_DEFAULTS["paper"] if self.recipe == "paper" else {}
        recipe = self.recipe or base.fit.recipe
        return base.replace(recipe=recipe, diversity=self.diversity, **paper)


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """What `run_seed` / `run_experiment` run.

    Attributes:
        seeds: the seeds (each a whole independent experiment).
        recipes: `RECIPES` to run, each with every AL strategy.
        strategies: registered names (`STRATEGIES`) or import paths, in run order; the peers
            (`registries.is_peer`) run once per noise level, after the recipes' runs (they
            learn no objective).
        diversity: D^k variants of the pool strategy (`DIVERSITY_VARIANTS`), one run each
            where the pool score uses D^k (see `runs`).
        flip_probs: label noise levels: the oracle flips each label with this probability
            (0 = the paper's deterministic Pi_kappa); every run is made at every level.
        beta: Bradley-Terry rationality of the oracle per just noticeable difference of its
            taste (P(first preferred) = sigmoid(beta * d), d in steps of settling time for the
            paper's rule); None = the hard decision.
        oracles: who answers (`registries.LABELLERS` names or import paths), a sweep axis:
            every run is made with each; "paper" (the default) is the paper's rule.
        oracle_options: options of each oracle by its name (the person model's ``beta`` and
            ``flip_prob`` come from ``beta`` and ``flip_probs``).
        oracle_timeout: seconds an oracle may take per answer (None: no limit).
        n_test: number of held-out test initial states.
        n_curve: the first this many test states evaluate every theta^k (the test curves).
        ceiling_budget: evaluations of each scored taste's ceiling search (CMA-ES,
            `experiment.ceiling`), the yardstick of the gap closed; 0: no ceiling.
        ceiling_states: the training states of that search (none of them a test state).
        plant: a registered plant, a YAML file or package.module:factory
            (`prefmpc_plant.registry.plant_by_name`; `prefmpc experiment` takes its learning
            defaults for the options not given).
        al: sizes and training settings of every loop (its ``seed``, ``strategies``,
            ``recipe`` and ``diversity`` are set per seed / per run; its acquisition and QS
            state apply to the prefmpc runs, the paper's runs keep the paper's).
    """

    seeds: tuple[int, ...] = tuple(range(20))
    recipes: tuple[str, ...] = RECIPES.names()
    strategies: tuple[str, ...] = STRATEGIES.names(untagged="peer")
    diversity: tuple[str, ...] = (DEFAULT_DIVERSITY,)
    flip_probs: tuple[float, ...] = (0.0,)
    beta: float | None = None
    oracles: tuple[str, ...] = ("paper",)
    oracle_options: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    oracle_timeout: float | None = DEFAULT_TIMEOUT
    n_test: int = 200
    n_curve: int = 50
    ceiling_budget: int = 0
    ceiling_states: int = 64
    plant: str = "oscillating_masses"
    al: ALConfig = dataclasses.field(default_factory=lambda: ALConfig.flat(recipe="prefmpc"))

    def __post_init__(self) -> None:
        for name in ("seeds", "recipes", "strategies", "diversity", "flip_probs", "oracles"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ValueError(f"seeds must be distinct non-negative integers, got {self.seeds}")
        parse_list(",".join(self.recipes), RECIPES, "recipes")
        parse_list(",".join(self.strategies), STRATEGIES, "strategies")
        parse_list(",".join(self.diversity), DIVERSITY_VARIANTS, "diversity variants")
        parse_floats(",".join(map(str, self.flip_probs)), "flip probabilities")
        parse_list(",".join(self.oracles), LABELLERS, "oracles")
        stray = sorted(set(self.oracle_options) - set(self.oracles))
        if stray:
            raise ValueError(f"oracle options for {stray}, which are not among the oracles")
        if self.beta is not None and not self.beta > 0.0:
            raise ValueError("beta must be > 0")
        if self.n_test < 1 or self.n_curve < 1:
            raise ValueError("n_test and n_curve must be >= 1")
        if self.ceiling_budget < 0 or self.ceiling_states < 1:
            raise ValueError("ceiling_budget must be >= 0 and ceiling_states >= 1")
        object.__setattr__(self, "n_curve", min(self.n_curve, self.n_test))

    @property
    def noisy(self) -> bool:
        return self.beta is not None or any(p > 0.0 for p in self.flip_probs)

    def runs(self) -> tuple[Run, ...]:
        """Every run of one seed, in run order: by noise level, recipe, strategy, variant, then
        the peers of that noise level.

        Names: "<recipe>/<strategy>" ("pool[<variant>]" for the other D^k variants), a peer's
        "<strategy>", with "@<oracle>" appended for an oracle other than "paper", then
        "@flip<p>" at a noise level p > 0. D^k variants are runs
        only where the pool score uses D^k: the paper's runs, and prefmpc's with
        ``al.query.acquisition == "ud"``.
        """
        out = []
        learners = [s for s in self.strategies if not is_peer(s)]
        peers = [s for s in self.strategies if is_peer(s)]
        for flip, oracle in itertools.product(self.flip_probs, self.oracles):
            suffix = ("" if oracle == "paper" else f"@{oracle}") + (
                f"@flip{flip:g}" if flip > 0.0 else ""
            )
            for recipe in self.recipes:
                for s in learners:
                    uses_dk = recipe == "paper" or self.al.query.acquisition == "ud"
                    variants = self.diversity if s == "pool" and uses_dk else (DEFAULT_DIVERSITY,)
                    for v in variants:
                        base = s if s != "pool" or v == DEFAULT_DIVERSITY else f"pool[{v}]"
                        out.append(Run(f"{recipe}/{base}{suffix}", recipe, s, v, flip, oracle))
            out += [Run(f"{s}{suffix}", None, s, DEFAULT_DIVERSITY, flip, oracle) for s in peers]
        return tuple(out)

    def settings(self) -> dict[str, Any]:
        """`to_dict` without the `AXES`: what every loop of the sweep is run with."""
        return {k: v for k, v in self.to_dict().items() if k not in AXES}

    def to_dict(self) -> dict[str, Any]:
        al = self.al.to_flat()
        for k in ("seed", "strategies", "diversity", "recipe"):
            al.pop(k)
        return {
            "seeds": list(self.seeds),
            "recipes": list(self.recipes),
            "strategies": list(self.strategies),
            "diversity": list(self.diversity),
            "flip_probs": list(self.flip_probs),
            "beta": self.beta,
            "oracles": list(self.oracles),
            "oracle_options": {k: dict(v) for k, v in self.oracle_options.items()},
            "runs": [r.name for r in self.runs()],
            "n_test": self.n_test,
            "n_curve": self.n_curve,
            "ceiling_budget": self.ceiling_budget,
            "ceiling_states": self.ceiling_states,
            "plant": self.plant,
            "al": jsonable(al),
        }
