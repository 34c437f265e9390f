"""Sphinx directives of the generated references: ``prefmpc-settings`` (configuration) and
``prefmpc-modules`` (the API).

A configuration dataclass's settings (`prefmpc_common.config.Setting`: name, default, type,
description) are at once node parameters, flags of ``prefmpc run`` / ``prefmpc experiment`` and
launch arguments. This directive renders one table row per setting, reading each of those from
where it is defined, never typed again: the flags from the real argparse parsers of the
``prefmpc`` command (so a renamed flag shows renamed), the launch arguments from
`prefmpc_bringup.launch_args`, the shared values from the bringup's parameter file::

    ```{prefmpc-settings} prefmpc_learner.config.settings:AL_SETTINGS
    :nodes: learner
    ```
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import pkgutil
import re
from collections.abc import Iterable
from typing import Any, ClassVar

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective

COLUMNS = (
    ("parameter", 14),
    ("prefmpc run", 16),
    ("prefmpc experiment", 16),
    ("launch", 8),
    ("type", 6),
    ("default", 10),
    ("description", 40),
)


def load(target: str) -> Any:
    """The attribute named by ``package.module:attribute``."""
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


@functools.cache
def flags(command: str) -> dict[str, str]:
    """dest -> the flag(s) of one ``prefmpc`` subcommand, from its real parser."""
    from prefmpc_bringup.cli import build_parser

    parser = build_parser([command])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[
        command
    ]
    found: dict[str, str] = {}
    for action in sub._actions:
        long = [o for o in action.option_strings if o.startswith("--")]
        if long and action.dest not in found:
            found[action.dest] = " / ".join(long)
    return found


@functools.cache
def launch_arguments() -> frozenset[str]:
    from prefmpc_bringup.launch_args import learner_arguments

    return frozenset(name for name, _ in learner_arguments())


@functools.cache
def shared_values() -> dict[str, Any]:
    """The values the bringup's parameter file gives every node (its ``/**`` section)."""
    from prefmpc_bringup.params_file import ALL_NODES, default_params_file, sections

    return sections(default_params_file()).get(ALL_NODES, {})


def shown(value: Any) -> str:
    return ",".join(map(str, value)) if isinstance(value, (list, tuple)) else repr(value)


def cell(text: str, literal: bool = False) -> nodes.entry:
    inline = nodes.literal(text, text) if literal and text else nodes.Text(text or "—")
    return nodes.entry("", nodes.paragraph("", "", inline))


def row(cells: Iterable[nodes.entry]) -> nodes.row:
    result = nodes.row()
    result.extend(cells)
    return result


def groups(cls: type) -> dict[str, str]:
    """flat name -> its group, of a configuration dataclass made of groups (``ALConfig``:
    ``sizes``, ``fit``, ...), so that the reference shows where a field lives
    (``config.sizes.n_steps``) beside the flat name users type."""
    found = {}
    for group in dataclasses.fields(cls):
        kind = group.default_factory  # a group's default is its dataclass
        if dataclasses.is_dataclass(kind):
            found.update({f.name: group.name for f in dataclasses.fields(kind)})
    return found


class SettingsTable(SphinxDirective):
    """One row per setting: its parameter, flags, launch argument, type, default, description."""

    required_arguments = 1
    option_spec: ClassVar[dict[str, Any]] = {
        "nodes": directives.unchanged,
        "groups": directives.unchanged,
    }

    def run(self) -> list[nodes.Node]:
        schema = load(self.arguments[0])
        owners = self.options.get("nodes", "")
        group = groups(load(self.options["groups"])) if "groups" in self.options else {}
        shared = shared_values()
        table = nodes.table(classes=["prefmpc-settings"])
        group = nodes.tgroup(cols=len(COLUMNS))
        table += group
        group.extend(nodes.colspec(colwidth=width) for _, width in COLUMNS)
        head = nodes.thead()
        head += row(cell(name) for name, _ in COLUMNS)
        body = nodes.tbody()
        for s in schema:
            default = shown(s.default)
            if s.name in shared:
                default += f" (/** in graph.yaml: {shown(shared[s.name])})"
            kind = f"list of {s.item.__name__}" if s.kind is tuple else s.kind.__name__
            body += row(
                (
                    cell(f"{group[s.name]}.{s.name}" if s.name in group else s.name, literal=True),
                    cell(flags("run").get(s.name, ""), literal=True),
                    cell(flags("experiment").get(s.name, ""), literal=True),
                    cell(f"{s.name}:=" if s.name in launch_arguments() else "", literal=True),
                    cell(kind),
                    cell(default, literal=True),
                    cell(s.description),
                )
            )
        group += head
        group += body
        caption = f"{len(schema)} settings of {self.arguments[0]}"
        if owners:
            caption += f"; read-only parameters of the node(s): {owners}"
        table.insert(0, nodes.title(caption, caption))
        self.env.note_dependency(importlib.import_module(self.arguments[0].split(":")[0]).__file__)
        return [table]


def public_modules(package: Any, excluded: set[str]) -> list[tuple[str, bool]]:
    """(name, is a package) of `package` and every module under it whose name has no part
    starting with ``_``, but `excluded`."""
    below = pkgutil.walk_packages(package.__path__, package.__name__ + ".")
    public = sorted(
        (info.name, info.ispkg)
        for info in below
        if not any(part.startswith("_") for part in info.name.split("."))
        and info.name not in excluded
    )
    return [(package.__name__, True), *public]


class ModuleReference(SphinxDirective):
    """``automodule`` of every public module of a package (no name part starting with ``_``),
    found by walking the package, so that a module added or moved is documented without an
    edit. Used from reStructuredText (an ``eval-rst`` block), as autodoc's output is."""

    required_arguments = 1
    option_spec: ClassVar[dict[str, Any]] = {"exclude": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        package = importlib.import_module(self.arguments[0])
        excluded = set(self.options.get("exclude", "").split())
        found = public_modules(package, excluded)
        lines = StringList()
        source = self.get_source_info()[0]
        for name, is_package in found:
            # a package's own page entry is its docstring: its members are its modules'
            options = ["   :no-members:"] if is_package else []
            for text in (f".. rubric:: {name}", "", f".. automodule:: {name}", *options, ""):
                lines.append(text, source)
        container = nodes.container()
        self.state.nested_parse(lines, self.content_offset, container)
        return container.children


CODE = re.compile(r"(``.*?``|`[^`]*`)")


def plain_notation(app, what, name, obj, options, lines: list[str]) -> None:
    """Docstrings here are prose in the code's own notation, not reStructuredText: ``|x|`` is a
    norm, ``/**`` the ROS wildcard. Escape those two outside code spans, so that reST shows them
    as written instead of reading a substitution or an emphasis. And an attribute's docstring is
    prose too: napoleon (which runs after this) would read the text before its first colon as
    the attribute's type, so it is given an empty one."""
    for i, line in enumerate(lines):
        parts = CODE.split(line)
        for j in range(0, len(parts), 2):
            parts[j] = parts[j].replace("|", "\\|").replace("/**", "/\\*\\*")
        lines[i] = "".join(parts)
    if what in ("attribute", "data", "property") and lines:
        lines[0] = ": " + lines[0]


def setup(app) -> dict[str, Any]:
    app.connect("autodoc-process-docstring", plain_notation, priority=400)  # before napoleon
    app.add_directive("prefmpc-settings", SettingsTable)
    app.add_directive("prefmpc-modules", ModuleReference)
    return {"parallel_read_safe": True, "parallel_write_safe": True, "version": "1"}
