"""`make_loop`: the loop of any strategy, by its registered name or import path."""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.loop.problem import Problem
from prefmpc_learner.registries import STRATEGIES

__all__ = ["make_loop"]


def make_loop(
    problem: Problem,
    strategy: str,
    config: ALConfig,
    rng: np.random.Generator,
    name: str | None = None,
) -> Any:
    """The ask/tell loop of ``strategy`` (`prefmpc_learner.registries.STRATEGIES`) on
    ``problem``; ``name`` prefixes its identifiers (default: the strategy's name)."""
    return STRATEGIES.load(strategy).loop(problem, config, rng, name or strategy)
