"""`make_labeller`: a labeller from a name, an import path or a ready object."""

from __future__ import annotations

from typing import Any

from prefmpc_common.registry import RegistryError
from prefmpc_learner.labellers.protocol import Labeller, LabellerContext
from prefmpc_learner.registries import LABELLERS

__all__ = ["is_labeller", "make_labeller"]


def is_labeller(obj: Any) -> bool:
    """Whether ``obj`` is a labeller object (not a class): it has ``compare`` and ``describe``."""
    return not isinstance(obj, type) and isinstance(obj, Labeller)


def make_labeller(spec: str | Labeller, context: LabellerContext) -> Labeller:
    """The labeller ``spec`` stands for: a `Labeller` is itself; a registered name or an import
    path ``package.module:attribute`` names a factory ``factory(context) -> Labeller`` (or a
    labeller object, used as it is: then the context's options must be empty). Every failure
    is a ValueError that names ``spec``."""
    if is_labeller(spec):
        if context.options:
            raise ValueError(
                f"labeller {spec!r} is an object, it takes no options "
                f"(got {sorted(context.options)})"
            )
        return spec  # type: ignore[return-value]  # (a Labeller object, checked above)
    if not isinstance(spec, str):
        raise ValueError(f"labeller {spec!r}: give a name, an import path or a labeller object")
    try:
        target = LABELLERS.load(spec)
    except RegistryError as exc:
        raise ValueError(str(exc)) from None
    if is_labeller(target):
        if context.options:
            raise ValueError(
                f"labeller {spec!r} is an object, it takes no options "
                f"(got {sorted(context.options)})"
            )
        return target
    if not callable(target):
        raise ValueError(f"labeller {spec!r}: {target!r} is neither a factory nor a labeller")
    try:
        labeller = target(context)
    except Exception as exc:  # the user's factory, whatever it raised
        raise ValueError(f"labeller {spec!r}: {exc}") from exc
    if not is_labeller(labeller):
        raise ValueError(
            f"labeller {spec!r}: its factory returned {labeller!r}, which has no "
            "compare(first, second) and describe()"
        )
    return labeller
