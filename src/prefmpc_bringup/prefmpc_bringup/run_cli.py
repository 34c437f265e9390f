"""`prefmpc run`: the whole graph with the oracle or a person, one AL run, recorded to MCAP."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from prefmpc_bringup.params_file import (
    ALL_NODES,
    check_renamed,
    default_params_file,
    plant_defaults,
    sections,
)
from prefmpc_common.config import add_flags, given
from prefmpc_learner.config.settings import AL_SETTINGS, DEFAULT_STRATEGY, FLAGS, GRAPH_STRATEGIES
from prefmpc_learner.registries import LABELLERS
from prefmpc_plant.model import DEFAULT_PLANT
from prefmpc_plant.registry import PLANTS, PlantError

RUN_FILE = "run.json"  # the options of a run, for --resume
SAVED = ("processes", "params", "labeler", "no_record", "executor", "parameter_services",
         "max_restarts", "external_plant")  # fmt: skip
"""The options of `prefmpc run` that run.json keeps beside the parameter overrides."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--strategy",
        help=f"the learner's strategy: {', '.join(GRAPH_STRATEGIES)} or an import path "
        f"package.module:Strategy [{DEFAULT_STRATEGY}]",
    )
    parser.add_argument(
        "--plant",
        metavar="NAME|FILE|MODULE:FACTORY",
        help=f"the plant, for every node: {PLANTS.help()}; a YAML file of a linear model; or "
        "a factory of your own, package.module:factory (docs/plants.md). Its learning defaults "
        "(horizon, n_steps, eps, c0_log10_range) apply unless you set them "
        f"[{DEFAULT_PLANT}]",
    )
    parser.add_argument(
        "--external-plant",
        action="store_true",
        help="start no plant node: the plant is a process of yours (a simulator, a robot) "
        "behind /plant/state, /plant/reset and /plant/episode (docs/plants.md); --plant names "
        "its model for the MPC, the learner and the labellers",
    )
    parser.add_argument(
        "--out", type=Path, help="results folder, new or empty (default: out/run-<date>-<time>)"
    )
    parser.add_argument(
        "--resume",
        type=Path,
        metavar="OUT",
        help="continue the run in OUT whose learner died, with its parameters (OUT/run.json): "
        "its labels are reused, none is asked again, the end is the uninterrupted run's",
    )
    parser.add_argument("--processes", action="store_true", help="each node in its own OS process")
    parser.add_argument(
        "--max-restarts",
        type=int,
        default=3,
        metavar="N",
        help="--processes: restart each node that dies up to N times [3] (the learner, when "
        "killed, with its durable labels); 0: the first exit ends the run",
    )
    parser.add_argument(
        "--params", type=Path, help="a parameter file instead of the bringup's config/graph.yaml"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NODE.PARAM=VALUE",
        help="override one parameter (YAML value) of one node, e.g. --set oracle.flip_prob=0.1, "
        "or of every node, e.g. --set eps=0.1",
    )
    parser.add_argument(
        "--labeler",
        choices=("oracle", "human"),
        default="oracle",
        help="who answers the preference queries: the automatic oracle or a person (web page)",
    )
    parser.add_argument(
        "--oracle",
        metavar="NAME|package.module:factory",
        help=f"the oracle's labeller (default paper): {LABELLERS.help()}; the oracle node's "
        "parameter labeller",
    )
    parser.add_argument(
        "--oracle-options",
        metavar="YAML",
        help="the oracle's options, a YAML mapping, e.g. '{output: y2, temperature: 2}' (the "
        "oracle node's parameter labeller_options)",
    )
    parser.add_argument("--no-record", action="store_true", help="run without the recorder")
    parser.add_argument(
        "--executor",
        choices=("single", "events"),
        default="single",
        help="one-process executor: rclpy's SingleThreadedExecutor (default) or its experimental "
        "EventsExecutor (about 2x the ticks/s; see docs/graph.md for its caveats)",
    )
    parser.add_argument(
        "--parameter-services",
        action="store_true",
        help="one-process mode: start every node's parameter services (ros2 param); they cost "
        "tick rate, and --processes always has them",
    )
    add_flags(
        parser.add_argument_group(
            "learning (the learner's parameters; a flag not given leaves the parameter file's "
            "value, else the default in brackets)"
        ),
        AL_SETTINGS,
        FLAGS,
    )


def overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides from the flags that were given (``/**``: every node).

    A parameter that the parameter file sets under ``/**`` (shared, as the MPC's and the
    learner's horizon) is overridden for every node, never for one alone.
    """
    params = args.params or default_params_file()
    found = sections(params)
    for node, values in found.items():
        check_renamed(node, values)
    everywhere = set(found.get(ALL_NODES, {}))
    result: dict[str, dict[str, Any]] = {}
    if (args.oracle or args.oracle_options) and args.labeler != "oracle":
        raise SystemExit("prefmpc run: --oracle and --oracle-options choose the oracle's "
                         "labeller: they need --labeler oracle")  # fmt: skip
    if args.oracle:
        try:
            LABELLERS.check(args.oracle)
        except ValueError as exc:
            raise SystemExit(f"prefmpc run: --oracle: {exc}") from None
        result["oracle"] = {"labeller": args.oracle}
    if args.oracle_options:
        result.setdefault("oracle", {})["labeller_options"] = args.oracle_options
    if args.strategy:
        result["learner"] = {"strategy": args.strategy}
    if args.plant:
        result[ALL_NODES] = {"model": args.plant}
    for name, value in given(args, AL_SETTINGS).items():
        result.setdefault(ALL_NODES if name in everywhere else "learner", {})[name] = value
    for item in args.set:
        target, sep, value = item.partition("=")
        node, _, param = target.rpartition(".")
        if not (sep and param):
            raise SystemExit(f"--set wants NODE.PARAM=VALUE or PARAM=VALUE, got {item!r}")
        node = node or ALL_NODES
        check_renamed(node, {param: value})
        if node != ALL_NODES and param in everywhere:
            raise SystemExit(
                f"--set {target}: {param} is shared by every node (/** in {params}); "
                f"use --set {param}=VALUE"
            )
        result.setdefault(node, {})[param] = yaml.safe_load(value)
    return result


def with_plant_defaults(
    args: argparse.Namespace, run_overrides: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    """The overrides with the plant's learning defaults (`prefmpc_plant.model.LEARNING_DEFAULTS`)
    for what the user did not set (a flag, --set, their --params file): a shared value for
    every node, the others the learner's. PlantError with the reason for a plant that cannot
    be used (`main` says it before any node starts)."""
    params = args.params or default_params_file()
    found = sections(params)
    model = str(
        run_overrides.get(ALL_NODES, {}).get("model")
        or found.get(ALL_NODES, {}).get("model")
        or DEFAULT_PLANT
    )
    chosen = {name for values in run_overrides.values() for name in values}
    if args.params:
        chosen |= {name for values in found.values() for name in values}
    result = {node: dict(values) for node, values in run_overrides.items()}
    for node, values in plant_defaults(model, chosen).items():
        result.setdefault(node, {}).update(values)
    return result


def learner_values(settings) -> dict[str, Any]:
    """The learner's strategy and ALConfig values in this run: defaults, file, overrides."""
    from prefmpc_bringup.params_file import given as file_values

    defaults = {s.name: s.default for s in AL_SETTINGS}
    return {
        "strategy": DEFAULT_STRATEGY,
        **defaults,
        **file_values(settings.params_file, "learner"),
        **settings.parameters("learner"),
    }


def print_status(msg) -> None:
    if msg.state == msg.STATE_ERROR:
        print(f"[learner] error: {msg.message}", flush=True)
    elif msg.message == "retrained":
        print(
            f"[{msg.strategy}] iteration {msg.iteration:2d}/{msg.iterations}  "
            f"labels {msg.n_labels:3d}  loss {msg.loss:8.4f}  evaluation settling "
            f"mean {msg.eval_mean_settling_time:5.2f} max {msg.eval_max_settling_time:4.0f}",
            flush=True,
        )
    elif msg.state == msg.STATE_INITIALIZING:
        print(f"[{msg.strategy}] {msg.message}", flush=True)


def unwritable(out: Path) -> str | None:
    """Why nothing can be written to `out` (a read-only folder, a full disk), or None: checked
    before any node starts, so that a run never fails at its first label or bag chunk."""
    probe = out / ".prefmpc-write-check"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with probe.open("wb") as f:
            f.write(b"\0" * 4096)  # a page: a full disk refuses it
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        return exc.strerror or str(exc)
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    return None


def page_url(settings) -> str:
    """The labelling page's URL; beyond loopback with a token, made here if none was given."""
    from prefmpc_human.web import is_loopback, new_token

    human = settings.parameters("human")
    host, port = str(human.get("host", "127.0.0.1")), human.get("port", 8765)
    token = str(human.get("token", "") or "")
    if not token and not is_loopback(host):
        token = new_token()
        settings.overrides.setdefault("human", {})["token"] = token
    name = f"[{host}]" if ":" in host else host
    return f"http://{name}:{port}/" + (f"?token={token}" if token else "")


def resumed(args: argparse.Namespace) -> tuple[dict[str, Any], str]:
    """The saved options of the run in `args.resume` (its run.json), as the arguments now, and
    where its new recording goes; SystemExit with the reason when there is nothing to resume."""
    out: Path = args.resume
    saved = out / RUN_FILE
    if not saved.is_file():
        raise SystemExit(f"prefmpc run: nothing to resume in {out} (no {RUN_FILE})")
    if (out / "summary.json").exists():
        raise SystemExit(f"prefmpc run: the run in {out} has finished (summary.json)")
    options = json.loads(saved.read_text())
    for name, value in options["args"].items():
        setattr(args, name, value)
    args.params = Path(args.params) if args.params else None
    args.out = out
    bag = next(f"bag.resume{n}" for n in range(1, 10**6) if not (out / f"bag.resume{n}").exists())
    return options["overrides"], bag


def main(args: argparse.Namespace) -> int:
    from prefmpc_bringup.graph_run import (
        EXIT_CANNOT_WRITE,
        RunSettings,
        StorageError,
        run_in_process,
        run_in_processes,
    )

    bag: str | None = None
    if args.resume is not None:
        saved_overrides, bag = resumed(args)
    out = args.out or Path("out") / time.strftime("run-%Y%m%d-%H%M%S")
    if args.resume is None and out.exists() and any(out.iterdir()):
        print(f"prefmpc run: {out} exists and is not empty; choose a new --out", file=sys.stderr)
        return 2
    if (problem := unwritable(out)) is not None:
        print(f"prefmpc run: cannot write to {out}: {problem}", file=sys.stderr)
        return 2
    try:
        run_overrides = (
            with_plant_defaults(args, overrides(args)) if args.resume is None else saved_overrides
        )
    except PlantError as exc:
        print(f"prefmpc run: {exc}", file=sys.stderr)
        return 2
    settings = RunSettings(
        out=out,
        overrides=json.loads(json.dumps(run_overrides)),  # a copy: run.json keeps the user's
        record=not args.no_record,
        executor=args.executor,
        labeler=args.labeler,
        parameter_services=args.parameter_services,
        max_restarts=args.max_restarts,
        external_plant=args.external_plant,
    )
    if args.params:
        settings.params_file = args.params
    learner = learner_values(settings)
    if (problem := learner_problem(learner)) is not None:
        print(f"prefmpc run: {problem}", file=sys.stderr)
        return 2
    if args.resume is None:
        save_run(out, args, run_overrides)
    else:
        settings.overrides.setdefault("learner", {})["resume"] = True
        assert bag is not None  # resumed() named the resumed run's bag folder
        settings.overrides.setdefault("recorder", {})["output"] = str(out / bag)
        print(f"prefmpc run: resuming {out} with the labels of {out / 'labels.jsonl'}")
    mode = "one OS process per node" if args.processes else "one process, one executor"
    print(
        f"prefmpc run: {learner['strategy']}, {learner['iterations']} iterations, seed "
        f"{learner['seed']}, {mode}"
    )
    if args.labeler == "human":
        print(f"labelling page: {page_url(settings)}  (or: prefmpc label --list)", flush=True)
    if args.external_plant:
        print("no plant node (--external-plant): waiting for yours on /plant/reset", flush=True)
    recording = settings.parameters("recorder").get("output", settings.bag)  # (before restarts)
    start = time.monotonic()
    run = run_in_processes if args.processes else run_in_process
    try:
        summary = run(settings, print_status)
    except StorageError as exc:  # the disk the bag is on: not a node to restart
        print(f"prefmpc run: {exc}", file=sys.stderr)
        print(f"free space, then continue it with: prefmpc run --resume {out}", file=sys.stderr)
        return EXIT_CANNOT_WRITE
    except RuntimeError as exc:  # a node failed: the labels so far are durable
        print(f"prefmpc run: {exc}", file=sys.stderr)
        print(f"continue it with: prefmpc run --resume {out}", file=sys.stderr)
        return 1
    metrics, counts = summary["metrics"], summary["counts"]
    wall = time.monotonic() - start
    print(
        f"done in {wall:.1f} s: {metrics['n_labels']} labels, final evaluation settling mean "
        f"{metrics['eval_mean_settling']:.2f} max {metrics['eval_max_settling']} steps; "
        f"{counts['episodes']} episodes ({counts['reruns']} reruns), {counts['ticks']} ticks "
        f"({counts['ticks'] / max(wall, math.ulp(1.0)):.0f}/s), "
        f"{summary['theta_versions']} theta versions"
    )
    if counts.get("reused_labels"):
        print(f"{counts['reused_labels']} labels reused from the interrupted run")
    print(f"summary: {settings.summary_path}")
    if settings.record:
        print(f"recording: {recording}")
    return 0


def learner_problem(learner: dict[str, Any]) -> str | None:
    """Why the learner would refuse these values at its start (its strategy, its ALConfig), or
    None: said before any node starts."""
    from prefmpc_learner.config.al_config import ALConfig
    from prefmpc_learner.registries import STRATEGIES

    names = {s.name for s in AL_SETTINGS}
    try:
        strategy = STRATEGIES.load(str(learner["strategy"]))
        if not getattr(strategy, "in_graph", True):
            return f"strategy {learner['strategy']!r} is not for a graph run: choose from " + (
                ", ".join(GRAPH_STRATEGIES)
            )
        ALConfig.flat(**{k: v for k, v in learner.items() if k in names})
    except (ValueError, TypeError) as exc:
        return str(exc)
    return None


def save_run(out: Path, args: argparse.Namespace, run_overrides: dict[str, Any]) -> None:
    """OUT/run.json: what `--resume OUT` needs to start the same run again."""
    saved = {name: getattr(args, name) for name in SAVED}
    saved["params"] = str(saved["params"]) if saved["params"] else None
    (out / RUN_FILE).write_text(
        json.dumps({"args": saved, "overrides": run_overrides}, indent=1, sort_keys=True) + "\n"
    )
