"""Named, lazily imported extension points: strategies, scores, recipes, labellers, plants.

A `Registry` maps a name to an import path ``"package.module:attribute"`` and a one-line
summary. Nothing is imported until `Registry.load` asks for it, so a table of built-ins is a
leaf that any layer may import (a command's ``--help`` lists the names without loading JAX or
MuJoCo), and the code a name stands for may sit in any layer above it. A user's own
extension needs no registration: wherever a registered name is taken, an import path
``package.module:attribute`` is taken too (`Registry.load`), and `Registry.register` adds a
name at run time.

Plain Python, no rclpy: nodes, commands and the science modules share it.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["Entry", "Registry", "RegistryError", "is_import_path", "load_path"]


class RegistryError(ValueError):
    """A name that is neither registered nor an importable ``module:attribute``."""


def is_import_path(text: str) -> bool:
    """Whether ``text`` has the form ``package.module:attribute`` (not whether it imports)."""
    module, sep, attr = str(text).partition(":")
    return (
        bool(sep and module and attr)
        and all(p.isidentifier() for p in module.split("."))
        and (all(p.isidentifier() for p in attr.split(".")))
    )


def load_path(path: str, kind: str = "object") -> Any:
    """The attribute ``path`` = ``"package.module:attribute"`` names (dots in the attribute walk
    into it); every failure is a `RegistryError` that names the path and the reason."""
    if not is_import_path(path):
        raise RegistryError(f"{kind} {path!r}: an import path is 'package.module:attribute'")
    module_name, _, attr = path.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as exc:  # an import error of the user's module, whatever it raised
        raise RegistryError(f"{kind} {path!r}: cannot import {module_name!r}: {exc}") from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise RegistryError(f"{kind} {path!r}: {module_name!r} has no {attr!r}") from None
    return obj


@dataclass(frozen=True)
class Entry:
    """One registered name: what it loads (``target``, ``"package.module:attribute"``), a
    one-line ``summary`` for help texts and ``tags``: facts about it that a caller reads
    without importing it (e.g. a strategy that is a "peer")."""

    name: str
    target: str
    summary: str
    tags: frozenset[str] = frozenset()


class Registry:
    """The names of one kind of extension (``kind``, e.g. "labeller"), in registration order.

    Args:
        kind: what the names are, for messages ("strategy", "plant", ...).
        entries: (name, target, summary) or (name, target, summary, tags) of the built-ins.
    """

    def __init__(self, kind: str, entries: Iterable[tuple[Any, ...]] = ()) -> None:
        self.kind = kind
        self._entries: dict[str, Entry] = {}
        for entry in entries:
            self.register(*entry)

    def register(self, name: str, target: str, summary: str = "", tags: Iterable[str] = ()) -> None:
        """Add ``name`` for ``target`` (``"package.module:attribute"``); a name is registered
        once (a second registration of the same name is an error: two meanings)."""
        if not name or ":" in name or "," in name or name != name.strip():
            raise RegistryError(f"{self.kind} name {name!r}: no ':' or ',' and no spaces")
        if name in self._entries:
            raise RegistryError(f"{self.kind} {name!r} is registered already")
        if not is_import_path(target):
            raise RegistryError(f"{self.kind} {name!r}: target {target!r} is no import path")
        self._entries[name] = Entry(name, target, summary, frozenset(tags))

    def names(self, tagged: str | None = None, untagged: str | None = None) -> tuple[str, ...]:
        """The registered names, in registration order; those with the tag ``tagged`` and
        without the tag ``untagged`` when given."""
        return tuple(
            e.name
            for e in self._entries.values()
            if (tagged is None or tagged in e.tags) and (untagged is None or untagged not in e.tags)
        )

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[Entry]:
        return iter(self._entries.values())

    def entry(self, name: str) -> Entry:
        """The entry of a registered ``name``."""
        try:
            return self._entries[name]
        except KeyError:
            raise RegistryError(self._unknown(name)) from None

    def check(self, name: str) -> str:
        """``name`` if it is registered or has the form of an import path (not imported here:
        the error then comes from `load`), else a `RegistryError` listing the names."""
        if name in self._entries or is_import_path(name):
            return name
        raise RegistryError(self._unknown(name))

    def load(self, name: str) -> Any:
        """What ``name`` stands for: a registered name's target, or ``name`` itself read as
        ``"package.module:attribute"``."""
        target = self._entries[name].target if name in self._entries else self.check(name)
        return load_path(target, f"{self.kind} {name!r}")

    def help(self) -> str:
        """ "name (summary), ..." of every registered name, for an option's help text."""
        return "; ".join(f"{e.name} ({e.summary})" if e.summary else e.name for e in self)

    def _unknown(self, name: str) -> str:
        return (
            f"unknown {self.kind} {name!r}: choose from {', '.join(self.names())} "
            "or give an import path 'package.module:attribute'"
        )
