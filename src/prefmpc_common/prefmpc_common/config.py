"""Configuration dataclasses as the one schema: their fields become node parameters, command
flags and launch arguments, so a field added to a dataclass is configurable everywhere at once.

A configuration may be made of groups: a field whose default is itself a (frozen) dataclass
is a group, and its fields are settings under their own names (flat: a name is unique across
the groups, so parameters, flags and YAML keys do not change when a field moves between
groups). `build` and `construct` distribute flat names to the groups; `flat_fields` gives
them back.

Plain Python (no rclpy): the commands and the launch file use it without a ROS context;
`prefmpc_common.node.declare_config` declares the same fields as node parameters.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, TypeVar

T = TypeVar("T")
SCALARS = (bool, int, float, str)


@dataclasses.dataclass(frozen=True)
class Setting:
    """One field of a configuration dataclass: its name, default and description.

    ``default`` is as ROS parameters and YAML take it (a tuple as a list); ``kind`` is its type,
    ``item`` the element type of a list.
    """

    name: str
    default: Any
    kind: type
    item: type | None
    description: str

    def coerce(self, value: Any) -> Any:
        """`value` (from YAML, a flag or a parameter) as the dataclass field holds it."""
        if self.kind is tuple:
            assert self.item is not None  # settings() gives every list field its item type
            return tuple(self.item(v) for v in value)
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)  # YAML's 1 for a float field
        return value

    def parse(self, text: str) -> Any:
        """A command-line value: a comma list for a list field."""
        if self.kind is tuple:
            assert self.item is not None  # settings() gives every list field its item type
            return tuple(self.item(v) for v in text.split(",") if v.strip())
        return self.kind(text)


def _default(cls: type, f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise TypeError(f"{cls.__name__}.{f.name}: a parameter needs a default")


def _is_group(value: Any) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def _leaf_fields(cls: type) -> Iterator[tuple[type, dataclasses.Field, Any]]:
    """(owner class, field, default) of every field of `cls` and of its groups, in order."""
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = _default(cls, f)
        if _is_group(default):
            yield from _leaf_fields(type(default))
        else:
            yield cls, f, default


def settings(
    cls: type, descriptions: Mapping[str, str], skip: Iterable[str] = ()
) -> tuple[Setting, ...]:
    """The fields of the dataclass `cls` (and of its groups) but `skip`, described by
    `descriptions` (a field without one is described by its name, so that a new field is
    configurable at once)."""
    skipped = set(skip)
    result = []
    seen: set[str] = set()
    for owner, f, default in _leaf_fields(cls):
        if f.name in seen:
            raise TypeError(f"{cls.__name__}: the setting {f.name!r} is in two groups")
        seen.add(f.name)
        if f.name in skipped:
            continue
        kind: type
        ros_default: Any
        if isinstance(default, tuple):
            item = type(default[0]) if default else str
            kind, ros_default = tuple, list(default)
        elif isinstance(default, SCALARS):
            item, kind, ros_default = None, type(default), default
        else:
            raise TypeError(f"{owner.__name__}.{f.name}: {type(default).__name__} is no parameter")
        text = descriptions.get(f.name, f"{owner.__name__}.{f.name}")
        result.append(Setting(f.name, ros_default, kind, item, text))
    return tuple(result)


def construct(cls: type[T], values: Mapping[str, Any]) -> T:
    """`cls` from flat `values` (by setting name), each given to the group that holds it; a
    name that no field of `cls` or its groups has is a TypeError."""
    unused = dict(values)

    def make(owner: type) -> Any:
        kwargs = {}
        for f in dataclasses.fields(owner):
            if not f.init:
                continue
            if f.name in unused:
                kwargs[f.name] = unused.pop(f.name)
                continue
            default = _default(owner, f)
            if _is_group(default):
                kwargs[f.name] = make(type(default))
        return owner(**kwargs)

    # the groups are made (and validate themselves) before the whole
    instance = make(cls)
    if unused:
        raise TypeError(f"{cls.__name__} has no setting {', '.join(map(repr, unused))}")
    return instance


def flat_fields(config: Any) -> dict[str, Any]:
    """The settings of a configuration instance by name, its groups' fields in place."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if _is_group(value):
            out.update(flat_fields(value))
        elif f.init:
            out[f.name] = value
    return out


def build(cls: type[T], schema: Iterable[Setting], values: Mapping[str, Any], **fixed: Any) -> T:
    """An instance of the configuration dataclass `cls` from the `values` of its settings
    (missing ones: the defaults), each given to the group that holds it."""
    given = {s.name: s.coerce(values[s.name]) for s in schema if s.name in values}
    return construct(cls, {**given, **fixed})


def as_dict(config: Any) -> dict[str, Any]:
    """A configuration dataclass as JSON takes it: flat (groups in place), tuples as lists."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in flat_fields(config).items()}


def add_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    schema: Iterable[Setting],
    flags: Mapping[str, str] | None = None,
) -> None:
    """A flag per setting, ``--name-with-dashes`` (or ``--flags[name]``); a flag that was not
    given sets nothing (see `given`), so the defaults stay where the dataclass has them."""
    flags = flags or {}
    for s in schema:
        flag = "--" + flags.get(s.name, s.name).replace("_", "-")
        shown = ",".join(map(str, s.default)) if s.kind is tuple else s.default
        text = f"{s.description} [{shown}]".replace("%", "%%")
        if s.kind is bool:
            kind: dict[str, Any] = {"action": argparse.BooleanOptionalAction}
        else:
            kind = {
                "type": s.parse,
                "metavar": "A,B,.." if s.kind is tuple else s.kind.__name__.upper(),
            }
        parser.add_argument(flag, dest=s.name, default=argparse.SUPPRESS, help=text, **kind)


def given(args: argparse.Namespace, schema: Iterable[Setting]) -> dict[str, Any]:
    """The settings that the user passed as flags, as ROS parameters take them (lists)."""
    values = {s.name: getattr(args, s.name, None) for s in schema}
    return {k: list(v) if isinstance(v, tuple) else v for k, v in values.items() if v is not None}
