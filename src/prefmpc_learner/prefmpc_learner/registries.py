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
- `LABELLERS`: who answers a query (a factory ``factory(LabellerContext) -> Labeller``,
  `labellers.protocol`). Tag "held_out": a taste of the suite kept out of every design
  decision of the learner, on which the product is judged as on tastes nobody tuned on
  (docs: labellers); "person": a person model over a taste, not a taste.
"""

from __future__ import annotations

from prefmpc_common.registry import Registry

__all__ = ["ACQUISITIONS", "LABELLERS", "QS_STATES", "RECIPES", "STRATEGIES", "is_peer"]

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

LABELLERS = Registry(
    "labeller",
    [
        (
            "paper",
            f"{_L}.labellers.paper:make",
            "the paper's rule: first to settle ||y|| <= eps, then max |u|",
        ),
        (
            "output_settling",
            f"{_L}.labellers.output_settling:make",
            "first to settle one output (option output, default the first)",
        ),
        (
            "weighted_settling",
            f"{_L}.labellers.weighted_settling:make",
            "smallest weighted mean of the outputs' own settling times (option weights)",
        ),
        (
            "state_heavy",
            f"{_L}.labellers.quadratic:make_state_heavy",
            "smallest quadratic cost, states 1000x the inputs",
        ),
        (
            "input_heavy",
            f"{_L}.labellers.quadratic:make_input_heavy",
            "smallest quadratic cost, inputs 1000x the states",
        ),
        (
            "relative_motion",
            f"{_L}.labellers.quadratic:make_relative_motion",
            "[held out] smallest cost of neighbouring outputs' differences (cross terms)",
            ["held_out"],
        ),
        (
            "no_overshoot",
            f"{_L}.labellers.overshoot:make",
            "an overshooting run always loses, then first to settle",
        ),
        (
            "input_peak",
            f"{_L}.labellers.input_peak:make",
            "[held out] a run past half the input range always loses, then first to settle",
            ["held_out"],
        ),
        (
            "smooth_input",
            f"{_L}.labellers.smooth_input:make",
            "smallest sum of squared input steps plus output energy",
        ),
        (
            "itae",
            f"{_L}.labellers.itae:make",
            "[held out] smallest time-weighted absolute error",
            ["held_out"],
        ),
        (
            "deadline",
            f"{_L}.labellers.deadline:make",
            "[held out] settle by step N/3 first, then the least input energy",
            ["held_out"],
        ),
        (
            "bradley_terry",
            f"{_L}.labellers.persons:make_bradley_terry",
            "a person answering a taste (option taste) by Bradley-Terry, option temperature",
            ["person"],
        ),
        (
            "near_tie",
            f"{_L}.labellers.persons:make_near_tie",
            "a person answering a taste (option taste) by a coin on near-ties, option band",
            ["person"],
        ),
    ],
)


def is_peer(strategy: str) -> bool:
    """Whether ``strategy`` learns no objective (a registered name by its tag; an import path
    by its class's ``peer``, which imports it)."""
    if strategy in STRATEGIES:
        return "peer" in STRATEGIES.entry(strategy).tags
    return bool(getattr(STRATEGIES.load(strategy), "peer", False))
