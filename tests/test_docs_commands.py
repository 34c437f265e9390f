"""Every command shown in README.md and the docs is checked: parsed by its real parser, or run.

- `prefmpc ...` (also `.venv/bin/prefmpc`, `ros2 run prefmpc_bringup prefmpc`): parsed by the
  argparse parser of `prefmpc_bringup.cli`; `python -m MODULE ...` and `python SCRIPT ...`: by
  the module's own parser, its `main` stopped right after parsing.
- Quick commands run: every `--help`, and every block whose commands are all quick (an
  experiment of one seed and at most 2 iterations, `experiment_compare`), in a temporary folder.
  Long ones (a 20-seed experiment, a graph run) are parsed only: the tests of their modules run
  them at small sizes.
- Synopses (text blocks, inline code): every `--flag` must be an option of the command shown.
- Other commands: `make` targets exist, folders and files named exist, `ros2 run` executables
  are console scripts of their package, `ros2 launch` arguments are declared by the launch file,
  `ros2 service call` / `topic echo` names and request fields exist, the native install's Debian
  packages are the Dockerfile's, `dask scheduler` / `dask worker` take the options shown.
  `ros2` itself does not exist on this machine (the Jazzy wheels ship no CLI), so no `ros2`
  command runs here; `source` of a ROS setup file cannot run either.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import runpy
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from unittest import mock

import pytest
import yaml

from doc_blocks import ROOT, Command, Synopsis, doc_files, shell_commands, synopses

VENV_BIN = Path(sys.executable).parent
COMMANDS = [c for path in doc_files() for c in shell_commands(path)]
SYNOPSES = [s for path in doc_files() for s in synopses(path)]
HELP = frozenset({"--help", "-h"})
QUICK_MODULES = frozenset({"prefmpc_learner.experiment.compare"})
"""Modules whose commands in the docs read a quick run's output and finish in seconds."""


class Parsed(BaseException):
    """Raised by the patched `parse_args` once a command line parsed: the parser, the result (a
    BaseException, so that no `except Exception` of the command's own code stops it)."""


def parse_only(run: Callable[[], object]) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    """The first `ArgumentParser.parse_args` that `run` reaches, and what it parsed; nothing
    after it runs. A command line the parser refuses fails with the parser's own message."""
    original = argparse.ArgumentParser.parse_args

    def parse_args(self, args=None, namespace=None):
        raise Parsed(self, original(self, args, namespace))

    stderr = io.StringIO()
    with mock.patch.object(argparse.ArgumentParser, "parse_args", parse_args):
        try:
            with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
                run()
        except Parsed as done:
            return done.args[0], done.args[1]
        except SystemExit as exc:
            if exc.code in (0, None):  # --help: a valid command line, answered by the parser
                return argparse.ArgumentParser(), argparse.Namespace()
            pytest.fail(f"refused by its parser (exit {exc.code}): {stderr.getvalue().strip()}")
    pytest.fail("the command reached no argument parser")


def with_argv(argv: Sequence[str], run: Callable[[], object]) -> Callable[[], object]:
    def call() -> object:
        with mock.patch.object(sys, "argv", list(argv)):
            return run()

    return call


def prefmpc_parser(args: Sequence[str]) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    from prefmpc_bringup.cli import main

    return parse_only(lambda: main(list(args)))


def run_module(module: str) -> object:
    """`python -m module`, in this process (runpy's warning about a module imported before is
    moot here: the module's import has no side effects)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return runpy.run_module(module, run_name="__main__")


def module_parser(module: str, args: Sequence[str]):
    return parse_only(with_argv([module, *args], lambda: run_module(module)))


def script_parser(script: str, args: Sequence[str]):
    path = ROOT / script
    assert path.is_file(), f"{script}: no such file"

    def run() -> object:
        with mock.patch.object(sys, "path", [str(path.parent), *sys.path]):
            return runpy.run_path(str(path), run_name="__main__")

    return parse_only(with_argv([script, *args], run))


def python_parser(args: Sequence[str]):
    """The parser behind `python -m MODULE ...` or `python SCRIPT ...`."""
    if args[0] == "-m":
        return module_parser(args[1], args[2:])
    return script_parser(args[0], args[1:])


def subcommand(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[name]
    raise AssertionError(f"{parser.prog} has no subcommands")


def is_python(word: str) -> bool:
    return word in ("python", "python3", ".venv/bin/python")


def is_prefmpc(word: str) -> bool:
    return word in ("prefmpc", ".venv/bin/prefmpc")


# -- shell commands ----------------------------------------------------------------------------


def check_prefmpc(args: Sequence[str]) -> None:
    """Parsed by the real parser; a `prefmpc experiment` is then checked whole by its own
    `--dry-run` (every list and setting, as the run would check them, nothing run); a
    `prefmpc run` has its parameter overrides (`--set`, the parameter file) checked by the
    function the run itself checks them with."""
    _, namespace = prefmpc_parser(args)
    if HELP & set(args):
        return
    if args[0] == "experiment":
        from prefmpc_bringup.cli import main

        said = io.StringIO()
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            code = main([*args, "--dry-run"])
        assert code == 0, f"prefmpc experiment --dry-run refused it: {said.getvalue().strip()}"
    elif args[0] == "run" and namespace.resume is None:
        from prefmpc_bringup.run_cli import overrides

        overrides(namespace)


def check_make(args: Sequence[str]) -> None:
    targets = [a for a in args if "=" not in a and not a.startswith("-")]
    proc = subprocess.run(
        ["make", "-n", *targets], cwd=ROOT, capture_output=True, text=True,
        env={**os.environ, "MAKEFLAGS": ""},
    )  # fmt: skip
    assert proc.returncode == 0, f"make {' '.join(targets)}: {proc.stderr.strip()}"


def console_scripts(package: str) -> set[str]:
    setup = (ROOT / "src" / package / "setup.py").read_text()
    return set(re.findall(r'"(\w+) = [\w.]+:\w+"', setup))


def launch_arguments(package: str, launch_file: str) -> set[str]:
    path = ROOT / "src" / package / "launch" / launch_file
    assert path.is_file(), f"{package} has no launch file {launch_file}"
    from prefmpc_bringup.launch_args import learner_arguments

    declared = set(re.findall(r'DeclareLaunchArgument\(\s*"(\w+)"', path.read_text()))
    return declared | {name for name, _ in learner_arguments()}


def graph_names() -> set[str]:
    from prefmpc_common import names

    return {v for v in vars(names).values() if isinstance(v, str) and v.startswith("/")}


def check_ros2(args: Sequence[str]) -> None:
    verb = args[0]
    if verb == "run":
        package, executable = args[1], args[2]
        assert executable in console_scripts(package), f"{package} has no executable {executable}"
        if (package, executable) == ("prefmpc_bringup", "prefmpc"):
            check_prefmpc(args[3:])
    elif verb == "launch":
        known = launch_arguments(args[1], args[2])
        given = {a.split(":=")[0] for a in args[3:]}
        assert given <= known, f"not launch arguments: {sorted(given - known)}"
    elif verb == "service" and args[1] == "call":
        name, kind, request = args[2], args[3], yaml.safe_load(args[4])
        assert name in graph_names(), f"{name} is not a service of the graph"
        package, _, service = kind.split("/")
        module = __import__(f"{package}.srv", fromlist=[service])
        fields = getattr(module, service).Request.get_fields_and_field_types()
        assert set(request) <= set(fields), f"not fields of {kind}: {set(request) - set(fields)}"
    elif verb == "topic" and args[1] == "echo":
        topic = next(a for a in args[2:] if not a.startswith("-"))
        assert topic in graph_names(), f"{topic} is not a topic of the graph"
    else:
        pytest.fail(f"no check for ros2 {verb}")


def debian_packages() -> set[str]:
    """What docker/Dockerfile and .ci/run install with apt-get, and the Python 3 they start from."""
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    listed = re.findall(r"apt-get install -y --no-install-recommends\s+\\?\s*([^&]+)&&", dockerfile)
    words = " ".join(listed).replace("\\", " ").split()
    words += re.search(r"apt_packages=\(([^)]*)\)", ci).group(1).split()
    return {w for w in words if not w.startswith("-")} | {"python3"}


def check_apt(args: Sequence[str]) -> None:
    assert args[0] == "install", f"apt {args[0]}"
    unknown = {a for a in args[1:] if not a.startswith("-")} - debian_packages()
    assert not unknown, f"not installed by docker/Dockerfile or .ci/run: {sorted(unknown)}"


def check_pip(args: Sequence[str]) -> None:
    assert args[0] == "install", f"pip {args[0]}"
    files = [args[i + 1] for i, a in enumerate(args) if a == "-r"]
    assert files, "pip install of anything but a requirements file"
    pinned = set(re.findall(r"^[\w.\[\]-]+==\S+", (ROOT / "requirements.txt").read_text(), re.M))
    for name in files:
        lines = (ROOT / name).read_text().splitlines()
        pins = {ln.split("#")[0].strip() for ln in lines if ln.strip() and not ln.startswith("#")}
        assert pins <= pinned, f"{name}: pins not in requirements.txt: {sorted(pins - pinned)}"


def exists(path: str, cwd: Path = ROOT) -> None:
    assert (cwd / path).exists(), f"{path}: no such file or folder"


def check_pytest(args: Sequence[str]) -> None:
    """The test files named exist (the suite is not run from here: it runs this test)."""
    for path in (a for a in args if not a.startswith("-")):
        exists(path.split("::")[0])


def check_dask(args: Sequence[str]) -> None:
    """`dask scheduler` / `dask worker`: the subcommand exists and takes every option shown."""
    assert args[0] in ("scheduler", "worker"), f"dask {args[0]}"
    shown = subprocess.run([str(VENV_BIN / "dask"), args[0], "--help"], capture_output=True,
                           text=True, timeout=120, check=True).stdout  # fmt: skip
    for option in (a for a in args[1:] if a.startswith("--")):
        assert re.search(rf"{re.escape(option)}\b", shown), f"dask {args[0]}: no option {option}"


def check(command: Command, cwd: Path) -> Path:
    """Check one command; the folder the next one of its block starts in."""
    argv = list(command.argv)
    if argv[0] == "sudo":
        argv = argv[1:]
    head, args = argv[0], argv[1:]
    if is_prefmpc(head):
        check_prefmpc(args)
    elif is_python(head) and args[:2] == ["-m", "pytest"]:
        check_pytest(args[2:])
    elif is_python(head):
        python_parser(args)
    elif head == "make":
        check_make(args)
    elif head == "ros2":
        check_ros2(args)
    elif head in ("apt", "apt-get"):
        check_apt(args)
    elif head == "pip":
        check_pip(args)
    elif head == "cd":
        exists(args[0], cwd)
        return cwd / args[0]
    elif head == "source":
        # /opt/ros/jazzy (a native install) or the colcon install space: not on this machine
        assert args[0].startswith(("/opt/ros/", "install/")), f"source {args[0]}"
    elif head == "colcon":
        assert args == ["build"], f"colcon {' '.join(args)}"
        exists("src/prefmpc_bringup/package.xml", cwd)  # the workspace's src link
    elif head == "docker":
        exists(args[args.index("-f") + 1])
    elif head == "cp":
        assert (ROOT / args[-1]).is_dir(), f"cp into {args[-1]}: no such folder in the repo"
    elif head in ("pytest", ".venv/bin/pytest"):
        check_pytest(args)
    elif head in ("dask", ".venv/bin/dask"):
        check_dask(args)
    else:
        pytest.fail(f"no check for the command {head}")
    return cwd


# -- quick commands, run -------------------------------------------------------------------------


def is_quick(command: Command) -> bool:
    """A command this test runs: a --help, a one-seed experiment of at most 2 iterations, or the
    comparison of its output."""
    argv = list(command.argv)
    if HELP & set(argv):
        return True
    if is_python(argv[0]) and argv[1] == "-m" and argv[2] in QUICK_MODULES:
        return True
    if is_prefmpc(argv[0]) and argv[1] == "experiment":
        try:
            _, args = prefmpc_parser(argv[1:])
        except pytest.fail.Exception:  # reported by test_each_shown_command_is_valid
            return False
        return args.seeds.isdigit() and getattr(args, "iterations", 20) <= 2
    return False


def runnable(argv: Sequence[str]) -> list[str]:
    """The command line to run here: `prefmpc` and `python` from the venv, and an executable of
    `ros2 run` as the venv's console script of the same name (the same entry point)."""
    head = argv[0]
    if head == "ros2" and argv[1] == "run":
        return [str(VENV_BIN / argv[3]), *argv[4:]]
    if is_prefmpc(head):
        return [str(VENV_BIN / "prefmpc"), *argv[1:]]
    if is_python(head):
        return [sys.executable, *argv[1:]]
    raise AssertionError(f"cannot run {head}")


def run_help(command: Command) -> None:
    """A `--help`, run in this process (the same `main` as the console script, without a new
    interpreter's imports): it must print a usage and exit 0."""
    argv = list(command.argv)
    args = argv[4:] if argv[0] == "ros2" else argv[1:]
    from prefmpc_bringup.cli import main

    call = python_main if is_python(argv[0]) else main
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
        call(args)
    assert done.value.code in (0, None), f"{command.where}: exit {done.value.code}"
    assert "usage:" in out.getvalue(), f"{command.where}: printed no usage"


def python_main(args: Sequence[str]) -> object:
    if args[0] == "-m":
        return with_argv([args[1], *args[2:]], lambda: run_module(args[1]))()
    return with_argv(list(args), lambda: runpy.run_path(str(ROOT / args[0]), run_name="__main__"))()


def run_block(commands: Iterable[Command], cwd: Path) -> None:
    for command in commands:
        if HELP & set(command.argv):
            run_help(command)
            continue
        proc = subprocess.run(
            runnable(command.argv), cwd=cwd, capture_output=True, text=True, timeout=900
        )
        assert proc.returncode == 0, (
            f"{command.where}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
        )


# -- synopses ------------------------------------------------------------------------------------


def options(parser: argparse.ArgumentParser) -> set[str]:
    return {o for action in parser._actions for o in action.option_strings}


def synopsis_parser(words: list[str]) -> argparse.ArgumentParser:
    """The parser of the `prefmpc` subcommand or the `python -m` module a synopsis shows."""
    if is_prefmpc(words[0]):
        from prefmpc_bringup.cli import build_parser

        return subcommand(build_parser([words[1]]), words[1])
    module = words[2]

    def parse_args(self, args=None, namespace=None):
        raise Parsed(self, None)

    with mock.patch.object(argparse.ArgumentParser, "parse_args", parse_args):
        try:
            with_argv([module], lambda: run_module(module))()
        except Parsed as done:
            return done.args[0]
    raise AssertionError(f"{module} built no parser")


# -- the tests -----------------------------------------------------------------------------------


def block_of(command: Command) -> list[Command]:
    return [c for c in COMMANDS if c.block == command.block]


@pytest.mark.parametrize("command", COMMANDS, ids=[c.where for c in COMMANDS])
def test_each_shown_command_is_valid(command: Command) -> None:
    cwd = ROOT
    for earlier in block_of(command):
        if earlier == command:
            break
        if earlier.argv[0] == "cd":
            cwd = cwd / earlier.argv[1]
    check(command, cwd)


QUICK_BLOCKS = sorted({c.block for c in COMMANDS if all(is_quick(b) for b in block_of(c))})


@pytest.mark.parametrize("block", QUICK_BLOCKS)
def test_each_quick_block_runs(block: str, tmp_path: Path) -> None:
    run_block([c for c in COMMANDS if c.block == block], tmp_path)


HELPS = [c for c in COMMANDS if HELP & set(c.argv) and c.block not in QUICK_BLOCKS]
"""The --help commands of blocks that are not run whole."""


@pytest.mark.parametrize("command", HELPS, ids=[c.where for c in HELPS])
def test_each_help_runs(command: Command, tmp_path: Path) -> None:
    run_block([command], tmp_path)


@pytest.mark.parametrize("synopsis", SYNOPSES, ids=[s.where for s in SYNOPSES])
def test_each_synopsis_shows_only_real_flags(synopsis: Synopsis) -> None:
    words = synopsis.text.replace("[", " ").replace("]", " ").split()
    if words[0] == "ros2":
        known = launch_arguments(words[2], words[3])
        given = {w.split(":=")[0] for w in words[4:] if ":=" in w}
        assert given <= known, f"not launch arguments: {sorted(given - known)}"
        return
    flags = {w.split("=")[0] for w in words if re.fullmatch(r"--[a-z][a-z0-9-]*(=.*)?", w)}
    unknown = flags - options(synopsis_parser(words))
    assert not unknown, f"{synopsis.text}: not options: {sorted(unknown)}"


def test_the_docs_show_commands_of_every_kind_checked() -> None:
    """The extraction finds what the docs hold (a parser change that read nothing would pass)."""
    heads = {c.argv[0] for c in COMMANDS}
    assert {"make", ".venv/bin/prefmpc", "prefmpc", "ros2", "python"} <= heads
    run = [c for c in COMMANDS if c.block in QUICK_BLOCKS]
    assert any(c.argv[1:2] == ("experiment",) for c in run), "the experiment quick start runs"
    assert any(s.text.startswith("prefmpc experiment") for s in SYNOPSES)
