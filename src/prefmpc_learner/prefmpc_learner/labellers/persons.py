"""Person models as labellers: "bradley_terry" and "near_tie" answer any scored taste.

Both take the option ``taste`` (a labeller name or import path of a scored taste, default
"paper"); every other option goes to the taste. "bradley_terry" is the taste with the option
``temperature`` (default 1: a person who confuses runs one just noticeable difference apart 27%
of the time); "near_tie" with ``near_tie`` = the option ``band`` (default 1 JND: within it the
person answers by a coin). The same person models are options of every scored taste
(`noise`); these names only make them choosable where a name is all one can give.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from prefmpc_learner.labellers.build import make_labeller
from prefmpc_learner.labellers.protocol import LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste
from prefmpc_learner.registries import LABELLERS

__all__ = ["make_bradley_terry", "make_near_tie"]


def _person(context: LabellerContext, name: str, option: str, key: str) -> ScoredTaste:
    """The taste of the option ``taste`` with the person's ``option`` given to it as ``key``."""
    options: dict[str, Any] = dict(context.options)
    taste = options.pop("taste", "paper")
    if taste in LABELLERS.names(tagged="person"):
        raise ValueError(f"labeller {name!r}: taste {taste!r} is a person model, not a taste")
    options[key] = options.pop(option, 1.0)
    labeller = make_labeller(taste, replace(context, options=options))
    if not isinstance(labeller, ScoredTaste):
        raise ValueError(
            f"labeller {name!r}: taste {taste!r} is not a scored taste (ScoredTaste): "
            "a person model needs its scores"
        )
    return labeller


def make_bradley_terry(context: LabellerContext) -> ScoredTaste:
    return _person(context, "bradley_terry", "temperature", "temperature")


def make_near_tie(context: LabellerContext) -> ScoredTaste:
    return _person(context, "near_tie", "band", "near_tie")
