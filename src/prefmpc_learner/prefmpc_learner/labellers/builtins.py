"""`LABELLERS`: the built-in labellers by name (names and import paths only, nothing imported).

The suite's tastes marked "held out" are kept out of every design decision of the learner: the
product is judged on them as on tastes nobody tuned on (docs: labellers).
"""

from __future__ import annotations

from prefmpc_common.registry import Registry

__all__ = ["LABELLERS"]

_M = "prefmpc_learner.labellers"
LABELLERS = Registry(
    "labeller",
    [
        (
            "paper",
            f"{_M}.paper:make",
            "the paper's rule: first to settle ||y|| <= eps, then max |u|",
        ),
        (
            "output_settling",
            f"{_M}.output_settling:make",
            "first to settle one output (option output, default the first)",
        ),
        (
            "weighted_settling",
            f"{_M}.weighted_settling:make",
            "smallest weighted mean of the outputs' own settling times (option weights)",
        ),
        (
            "state_heavy",
            f"{_M}.quadratic:make_state_heavy",
            "smallest quadratic cost, states 1000x the inputs",
        ),
        (
            "input_heavy",
            f"{_M}.quadratic:make_input_heavy",
            "smallest quadratic cost, inputs 1000x the states",
        ),
        (
            "relative_motion",
            f"{_M}.quadratic:make_relative_motion",
            "[held out] smallest cost of neighbouring outputs' differences (cross terms)",
        ),
        (
            "no_overshoot",
            f"{_M}.overshoot:make",
            "an overshooting run always loses, then first to settle",
        ),
        (
            "input_peak",
            f"{_M}.input_peak:make",
            "[held out] a run past half the input range always loses, then first to settle",
        ),
        (
            "smooth_input",
            f"{_M}.smooth_input:make",
            "smallest sum of squared input steps plus output energy",
        ),
        ("itae", f"{_M}.itae:make", "[held out] smallest time-weighted absolute error"),
        (
            "deadline",
            f"{_M}.deadline:make",
            "[held out] settle by step N/3 first, then the least input energy",
        ),
        (
            "bradley_terry",
            f"{_M}.persons:make_bradley_terry",
            "a person answering a taste (option taste) by Bradley-Terry, option temperature",
        ),
        (
            "near_tie",
            f"{_M}.persons:make_near_tie",
            "a person answering a taste (option taste) by a coin on near-ties, option band",
        ),
    ],
)
