"""The commands that the docs show: fenced shell blocks and inline synopses, read from Markdown.

A shell block (```sh, bash, console, shell) holds commands as typed, one a line, a trailing
backslash continuing a line and `#` starting a comment; `&&` and `;` separate commands on a line.
In a console block only the lines after a `$ ` prompt are commands, the others their output.
A synopsis (a ```text block, or an inline code span) shows a command's shape with `[optional]`
parts and placeholders: only its flags can be checked.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHELL = frozenset({"sh", "bash", "console", "shell"})
GENERATED = ("docs/_build/", "docs/experiment/tables.md", "docs/peers/tables.md")
"""Files under docs/ that are not pages written by hand: the build, the experiment's tables."""
SYNOPSIS_START = re.compile(
    r"^(\.venv/bin/)?(prefmpc [a-z]+( |$)|python -m [a-z_.]+ |ros2 launch )"
)
"""A synopsis: a `prefmpc` subcommand, a `python -m` module or a launch file, with arguments."""


@dataclass(frozen=True)
class Command:
    """One command of a shell block: where it is shown, its words, the block it belongs to."""

    where: str  # path:line
    argv: tuple[str, ...]
    block: str  # path:line of the block's first line


@dataclass(frozen=True)
class Synopsis:
    """A command's shape as prose shows it: where, and its text."""

    where: str
    text: str


def doc_files() -> list[Path]:
    """README.md and every Markdown page of the site."""
    pages = sorted((ROOT / "docs").rglob("*.md"))
    return [ROOT / "README.md"] + [
        p for p in pages if not str(p.relative_to(ROOT)).startswith(GENERATED)
    ]


def fences(text: str) -> list[tuple[str, int, list[str]]]:
    """(language, first content line number, lines) of every fenced block."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        match = re.match(r"^(\s*)(`{3,}|~{3,})\s*([^\s`]*)", lines[i])
        if not match:
            i += 1
            continue
        indent, fence, language = match.groups()
        body, i = [], i + 1
        start = i + 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i][len(indent) :] if lines[i].startswith(indent) else lines[i])
            i += 1
        blocks.append((language.lower(), start, body))
        i += 1
    return blocks


def prose(text: str) -> str:
    """`text` with the lines of its fenced blocks (fences included) blanked: the same lines, so
    that a position in it is a position in the file."""
    lines, inside, fence = text.splitlines(), False, ""
    for i, line in enumerate(lines):
        match = re.match(r"^\s*(`{3,}|~{3,})", line)
        if not inside and match:
            inside, fence, lines[i] = True, match.group(1), ""
        elif inside:
            inside = not line.strip().startswith(fence)
            lines[i] = ""
    return "\n".join(lines)


def inline_spans(path: Path) -> list[tuple[str, str]]:
    """(path:line, text) of every inline code span outside the fenced blocks; a span may run
    over a line break, which counts as a space."""
    name = str(path.relative_to(ROOT))
    text = prose(path.read_text())
    return [
        (f"{name}:{text.count(chr(10), 0, m.start()) + 1}", " ".join(m.group(1).split()))
        for m in re.finditer(r"(?<!`)`([^`]+)`(?!`)", text)
    ]


def split_commands(words: list[str]) -> list[list[str]]:
    """A line's words cut at `&&` and `;`."""
    result: list[list[str]] = [[]]
    for word in words:
        if word in ("&&", ";"):
            result.append([])
        else:
            result[-1].append(word)
    return [c for c in result if c]


def shell_commands(path: Path) -> list[Command]:
    """Every command of the shell blocks of one Markdown file."""
    name = str(path.relative_to(ROOT))
    found = []
    for language, start, body in fences(path.read_text()):
        if language not in SHELL:
            continue
        block, pending, first = f"{name}:{start}", "", start
        for number, line in enumerate(body, start):
            if language == "console" and not pending:
                if not line.startswith("$ "):
                    continue  # a console block's output
                line = line[2:]
            if not pending:
                first = number
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1] + " "
                continue
            text, pending = pending + line, ""
            for argv in split_commands(shlex.split(text, comments=True)):
                found.append(Command(f"{name}:{first}", tuple(argv), block))
    return found


def synopses(path: Path) -> list[Synopsis]:
    """Every command shape of one file: the lines of its text blocks and its inline code spans
    that start with a command, outside the shell blocks."""
    name = str(path.relative_to(ROOT))
    text = path.read_text()
    found = []
    for language, start, body in fences(text):
        if language != "text":
            continue
        pending = ""
        for number, line in enumerate(body, start):
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1] + " "
                continue
            joined, pending = " ".join((pending + line).split()), ""
            if SYNOPSIS_START.match(joined):
                found.append(Synopsis(f"{name}:{number}", joined))
    for where, span in inline_spans(path):
        if SYNOPSIS_START.match(span):
            found.append(Synopsis(where, span))
    return found
