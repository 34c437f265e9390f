"""The `prefmpc` command: one entry point whose subcommands live in the modules that do the work."""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module with `add_arguments(parser)` and `main(args) -> int`, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("prefmpc_bringup.run_cli", "the whole graph with the oracle: one AL run, recorded"),
    "label": ("prefmpc_human.label_cli", "answer a pending preference query from the shell"),
    "report": (
        "prefmpc_analysis.report_cli",
        "the learning run rebuilt from its recording: figures, Markdown, JSON",
    ),
    "replay": (
        "prefmpc_analysis.replay_cli",
        "re-publish a recording with /clock, like ros2 bag play",
    ),
    "repair": (
        "prefmpc_bringup.bag_repair",
        "one complete recording (for rosbags too) from bags that a killed recorder left",
    ),
    "experiment": (
        "prefmpc_learner.experiment.cli",
        "the paper's comparison over many seeds, straight on the core (no graph)",
    ),
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of `argv`'s subcommand (every subcommand without `argv`): the options of
    `run` and `experiment` come from ALConfig, whose module imports JAX, which `label`,
    `report` and `replay` need not wait for."""
    chosen = next((a for a in argv if not a.startswith("-")), None) if argv is not None else None
    parser = argparse.ArgumentParser(
        prog="prefmpc",
        description="Learn an MPC objective from pairwise preferences, with active learning.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        sub = commands.add_parser(name, help=help_text, description=help_text)
        sub.set_defaults(module=module)
        if chosen in (None, name):
            importlib.import_module(module).add_arguments(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    return importlib.import_module(args.module).main(args)


if __name__ == "__main__":
    sys.exit(main())
