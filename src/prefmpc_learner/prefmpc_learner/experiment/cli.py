"""``prefmpc experiment``: the paper's Section 4 experiment over many seeds (no ROS).

The learning options are ALConfig's fields (`prefmpc_learner.config.settings`); `main` imports
`prefmpc_learner.experiment.driver`, which runs every loop as a task on a Dask cluster
(docs/sweeps.md). Also runnable alone:
``python -m prefmpc_learner.experiment.cli --seeds 0-9 --out DIR``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import yaml

from prefmpc_common.config import add_flags, build, given
from prefmpc_learner.config.settings import AL_SETTINGS, FLAGS
from prefmpc_learner.registries import LABELLERS, RECIPES, STRATEGIES
from prefmpc_plant.registry import PLANTS

EXPERIMENT_LISTS = ("seed", "recipe", "diversity")
"""ALConfig fields that the experiment varies over its own lists (--seeds, --recipes, ...)."""
OPTIONS = tuple(s for s in AL_SETTINGS if s.name not in EXPERIMENT_LISTS)
"""The ALConfig fields that are options of the experiment."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``prefmpc experiment`` (defaults: the paper's Section 4)."""
    parser.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    parser.add_argument("--out", required=True, help="output directory (created)")
    parser.add_argument(
        "--seeds", default="0-19", help='seeds: "0-19" (inclusive), "0,3,5", "2" or a mix'
    )
    parser.add_argument(
        "--recipes",
        default="paper,prefmpc",
        help=f"comma list of recipes ({RECIPES.help()}) or import paths "
        "package.module:Recipe; every strategy runs under each",
    )
    parser.add_argument(
        "--strategies",
        default="random,pool,qs,full",
        help=f"comma list of strategies ({STRATEGIES.help()}) or import paths "
        "package.module:Strategy; the peers learn no objective and run once per noise level "
        "with the label budget of the others, --initial-size + --iterations x --batch",
    )
    parser.add_argument(
        "--diversity",
        default="Dp+d",
        help='D^k variants of pool, e.g. "Dp+d,Dp,d,Dp*d,1": one pool run each, named '
        '"pool" (Dp+d) and "pool[<variant>]"',
    )
    parser.add_argument(
        "--flip-probs",
        default="0",
        help="label noise levels: the oracle flips each label with this probability; every run "
        'is made at each level, e.g. "0,0.1"',
    )
    parser.add_argument(
        "--beta",
        type=float,
        default=None,
        help="Bradley-Terry answers of every oracle: P(first preferred) = sigmoid(beta * d), d "
        "the score difference in the taste's just noticeable differences (settling steps for "
        "the paper's rule; beta = 1 / temperature)",
    )
    parser.add_argument(
        "--oracle",
        default="paper",
        help=f"comma list of oracles ({LABELLERS.help()}) or import paths "
        "package.module:factory; every run is made with each, named with @<oracle> for all but "
        "paper",
    )
    parser.add_argument(
        "--oracle-options",
        default="{}",
        help="the oracles' options, a YAML mapping by oracle, e.g. "
        "'{output_settling: {output: y2}, bradley_terry: {taste: itae, temperature: 2}}'",
    )
    parser.add_argument(
        "--oracle-timeout",
        type=float,
        default=5.0,
        help="seconds an oracle may take per answer (0: no limit); one that does not answer "
        "in time, raises or answers no label stops its run",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="workers of the local Dask cluster (default: os.cpu_count(); 1 = one worker "
        "thread in this process)",
    )
    parser.add_argument(
        "--scheduler",
        default="local",
        help="where the loops run: 'local' (a Dask LocalCluster of --jobs workers) or the "
        "address of a running Dask scheduler, e.g. tcp://HOST:8786 (docs/sweeps.md)",
    )
    parser.add_argument(
        "--scheduler-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="seconds to reach the scheduler and to see a worker; the sweep stops after this "
        "long without any worker",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep stored under --out: run only its missing loops",
    )
    parser.add_argument("--test-states", type=int, default=200, help="held-out test states")
    parser.add_argument(
        "--curve-states",
        type=int,
        default=50,
        help="the first this many test states evaluate every theta^k (test curves, labels to "
        "a target)",
    )
    parser.add_argument(
        "--ceiling-budget",
        type=int,
        default=0,
        help="evaluations of each scored oracle's ceiling search (CMA-ES with the taste's exact "
        "scores), the yardstick of the gap closed in the taste tables; 0: no ceiling",
    )
    parser.add_argument(
        "--ceiling-states", type=int, default=64, help="training states of the ceiling search"
    )
    parser.add_argument(
        "--ceiling-cache",
        default=None,
        help="folder where ceiling searches are kept and found again (same plant, taste, "
        "options and settings)",
    )
    parser.add_argument(
        "--plant",
        default="oscillating_masses",
        help=f"the plant: {PLANTS.help()}; a YAML file of a linear model; or a factory of your "
        "own, package.module:factory (docs/plants.md); its learning defaults (horizon, n_steps, "
        "eps, c0_log10_range) apply to the options not given",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="check the whole configuration (seeds, lists, every learning setting), say what "
        "would run, and run nothing",
    )
    add_flags(
        parser.add_argument_group(
            "learning (ALConfig; the prefmpc recipe's options apply to its runs)"
        ),
        OPTIONS,
        FLAGS,
    )


def oracle_options(text: str) -> dict[str, dict[str, Any]]:
    """The ``--oracle-options`` mapping {oracle: {option: value}}; ValueError if it is none."""
    try:
        options = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"--oracle-options is not YAML: {exc}") from None
    if not isinstance(options, dict) or not all(isinstance(v, dict) for v in options.values()):
        raise ValueError(f"--oracle-options must map each oracle to its options, got {text!r}")
    return {str(k): dict(v) for k, v in options.items()}


def check_oracles(config: Any) -> None:
    """Build every oracle of ``config`` once (with its noise), so that a bad name, path or
    option fails before any seed runs."""
    import numpy as np

    from prefmpc_learner.loop.drive import labeller_of
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    for oracle in config.oracles:
        options = dict(config.oracle_options.get(oracle, {}))
        if config.beta is not None:
            options["beta"] = config.beta
        if any(p > 0.0 for p in config.flip_probs):
            options["flip_prob"] = max(config.flip_probs)
        labeller_of(oracle, plant, config.al, np.random.default_rng(0), options)


def main(args: argparse.Namespace) -> int:
    """Run the experiment, write DIR/results.json, DIR/tables.md and the figures.

    Exit status: 0 every loop finished; 1 loops are missing (the outputs say which) or the
    scheduler cannot run the sweep; 2 bad options, or --out holds another sweep; 130 Ctrl-C.
    """
    from prefmpc_learner.config.al_config import ALConfig
    from prefmpc_learner.experiment import config as ex
    from prefmpc_learner.experiment.cluster import LOCAL, SchedulerError
    from prefmpc_learner.experiment.driver import incomplete, run_experiment
    from prefmpc_learner.experiment.store import StoreError
    from prefmpc_learner.loop.distances import DIVERSITY_VARIANTS
    from prefmpc_plant.registry import plant_by_name

    try:
        plant = plant_by_name(args.plant)  # checked: a bad plant is refused before anything runs
        learning = {**plant.defaults, **given(args, OPTIONS)}  # the plant's, unless given
        config = ex.ExperimentConfig(
            seeds=ex.parse_seeds(args.seeds),
            recipes=ex.parse_list(args.recipes, RECIPES, "recipes"),
            strategies=ex.parse_list(args.strategies, STRATEGIES, "strategies"),
            diversity=ex.parse_list(args.diversity, DIVERSITY_VARIANTS, "diversity variants"),
            flip_probs=ex.parse_floats(args.flip_probs, "flip probabilities"),
            beta=args.beta,
            oracles=ex.parse_list(args.oracle, LABELLERS, "oracles"),
            oracle_options=oracle_options(args.oracle_options),
            oracle_timeout=args.oracle_timeout if args.oracle_timeout > 0 else None,
            n_test=args.test_states,
            n_curve=args.curve_states,
            ceiling_budget=args.ceiling_budget,
            ceiling_states=args.ceiling_states,
            plant=args.plant,
            # recipe: the options are prefmpc's; each run sets its own (ExperimentConfig)
            al=build(ALConfig, OPTIONS, learning, recipe="prefmpc"),
        )
        al = config.al
        if args.jobs is not None and args.jobs < 1:
            raise ValueError("--jobs must be >= 1")
        if args.jobs is not None and args.scheduler != LOCAL:
            raise ValueError("--jobs sizes the local cluster; with --scheduler ADDRESS the "
                             "cluster's own workers run the loops")  # fmt: skip
        if not args.scheduler_timeout > 0.0:
            raise ValueError("--scheduler-timeout must be > 0")
        if (
            min(al.sizes.n_controllers, al.sizes.n_initial, al.sizes.n_eval, al.sizes.iterations)
            < 0
        ):
            raise ValueError("sizes must be non-negative")
        if al.sizes.n_controllers < 2 or al.sizes.n_initial < 1 or al.sizes.n_eval < 1:
            raise ValueError("need --controllers >= 2, --initial-size >= 1, --eval-states >= 1")
        check_oracles(config)
    except ValueError as exc:
        print(f"prefmpc experiment: error: {exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        print(
            f"prefmpc experiment: a valid configuration: {len(config.seeds)} seeds, recipes "
            f"{','.join(config.recipes)}, strategies {','.join(config.strategies)}, label noise "
            f"{','.join(map(str, config.flip_probs))}; --dry-run: nothing run, {args.out} untouched"
        )
        return 0
    try:
        doc = run_experiment(
            config, args.jobs, scheduler=args.scheduler, progress=not args.no_progress,
            out=args.out, resume=args.resume, timeout=args.scheduler_timeout,
            ceiling_cache=args.ceiling_cache,
        )  # fmt: skip
    except StoreError as exc:
        print(f"prefmpc experiment: error: {exc}", file=sys.stderr)
        return 2
    except SchedulerError as exc:
        print(f"prefmpc experiment: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"prefmpc experiment: interrupted; the finished loops are kept in {args.out}/loops "
              "and --resume runs the others", file=sys.stderr)  # fmt: skip
        return 130
    t, loops = doc["timing"], doc["timing"]["loops"]
    print(
        f"wrote {args.out}/results.json, tables.md and figures: {len(doc['seeds'])} seeds, "
        f"{loops['ran']} loops run ({loops['resumed']} resumed) in {t['total_s']:.1f} s on "
        f"{t['jobs']} worker(s)"
    )
    errors = (doc["summary"] or {}).get("errors") or {}
    for name, by_seed in errors.items():
        for seed, message in by_seed.items():
            print(f"prefmpc experiment: run {name} of seed {seed} stopped: {message}",
                  file=sys.stderr)  # fmt: skip
    if incomplete(doc):
        print(f"prefmpc experiment: incomplete: {loops['missing']} of {loops['total']} loops "
              f"missing (listed in {args.out}/tables.md and results.json); --resume runs them",
              file=sys.stderr)  # fmt: skip
        return 1
    return 1 if errors else 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="prefmpc experiment", description=__doc__)
    add_arguments(_parser)
    sys.exit(main(_parser.parse_args()))
