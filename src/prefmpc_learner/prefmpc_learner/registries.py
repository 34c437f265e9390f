"""The built-in extension points of the learner, by name: a leaf of names and import paths.

Each table is a `prefmpc_common.registry.Registry`; nothing here imports what the names stand
for, so the configuration, the commands' ``--help`` and the launch file list and check names
without loading the fits or JAX. Adding a built-in is one module and one line here; a user's
own is given by its import path ``package.module:attribute`` wherever a name is taken.

- `STRATEGIES`: how an AL run gets its pairs (a `loop.strategies.base.Strategy` subclass, or a
  peer's). Order matters: a loop's random stream is its position here
  (`loop.problem.split_generators`), so new names go at the end.
- `ACQUISITIONS`: the pool-based strategy's score (`loop.acquisitions.base.Acquisition`).
- `QS_STATES`: how query synthesis picks its state and opponent (`loop.qs_states.base`).
- `RECIPES`: how a theta is learned from the labels (`loop.recipes.base.Recipe`).
"""

from __future__ import annotations

from prefmpc_common.registry import Registry

__all__ = ["ACQUISITIONS", "QS_STATES", "RECIPES", "STRATEGIES", "is_peer"]

_L = "prefmpc_learner"

STRATEGIES = Registry(
    "strategy",
    [
        ("random", f"{_L}.loop.strategies.random:RandomSampling", "pool pairs drawn at random"),
        ("pool", f"{_L}.loop.strategies.pool:PoolBased", "the pool pairs of best acquisition"),
        ("qs", f"{_L}.loop.strategies.qs:QuerySynthesis", "new pairs with the learned MPC"),
        ("full", f"{_L}.loop.strategies.full:AllLabels", "every pool pair labelled", ["reference"]),
        ("glisp", f"{_L}.peers.glisp:GLISp", "peer: GLISp over C^0's weight box", ["peer"]),
        ("prefbo", f"{_L}.peers.prefbo:PreferenceBO", "peer: preference BO", ["peer"]),
    ],
)
"""Tags: "reference" (not for a graph run: "full" labels every pool pair, an experiment's
reference), "peer" (learns no objective: the experiment runs it once per noise level). A
strategy given by its import path says the same by its class attributes (`Strategy.in_graph`,
`Strategy.peer`), which `is_peer` reads."""
ACQUISITIONS = Registry(
    "acquisition",
    [
        ("ud", f"{_L}.loop.acquisitions.ud:UncertaintyDiversity", "the paper's U x D^k"),
        ("margin", f"{_L}.loop.acquisitions.ud:Margin", "U alone"),
        ("bald", f"{_L}.loop.acquisitions.bald:BALD", "expected information gain"),
        ("eer", f"{_L}.loop.acquisitions.eer:ExpectedErrorReduction", "expected error reduction"),
        ("decision", f"{_L}.loop.acquisitions.decision:Decision", "eer on the search's choice"),
    ],
)
QS_STATES = Registry(
    "query-synthesis state rule",
    [
        ("farthest", f"{_L}.loop.qs_states.farthest:Farthest", "eq:greedy_dist"),
        ("uniform", f"{_L}.loop.qs_states.uniform:Uniform", "uniform in X0"),
        ("uncertain", f"{_L}.loop.qs_states.uncertain:Uncertain", "largest information gain"),
        ("decision", f"{_L}.loop.qs_states.decision:Decision", "duel with the search's rivals"),
    ],
)
RECIPES = Registry(
    "recipe",
    [
        ("paper", f"{_L}.loop.recipes.paper:PaperRecipe", "the paper's two fits, kept by eval"),
        ("prefmpc", f"{_L}.loop.recipes.prefmpc:PrefmpcRecipe", "certified fit, label model"),
    ],
)


def is_peer(strategy: str) -> bool:
    """Whether ``strategy`` learns no objective (a registered name by its tag; an import path
    by its class's ``peer``, which imports it)."""
    if strategy in STRATEGIES:
        return "peer" in STRATEGIES.entry(strategy).tags
    return bool(getattr(STRATEGIES.load(strategy), "peer", False))
