"""``prefmpc experiment``: the paper's Section 4 experiment over many seeds (no ROS).

Only argparse at import time (the ``prefmpc`` command builds every subparser at start);
`main` imports `prefmpc_learner.experiment`, which does the work. Also runnable alone:
``python -m prefmpc_learner.experiment_cli --seeds 0-9 --out DIR``.
"""

from __future__ import annotations

import argparse
import sys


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
        help="comma list of paper (the paper's Section 4 recipe) and prefmpc (certified fit, "
        "label-only choices, stabilizing theta); every strategy runs under each",
    )
    parser.add_argument("--iterations", type=int, default=20, help="AL iterations")
    parser.add_argument(
        "--strategies",
        default="random,pool,qs,full",
        help="comma list of random, pool, qs, full",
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
        help="Bradley-Terry noise: P(first preferred) = sigmoid(beta * settling-time difference)",
    )
    parser.add_argument(
        "--acquisition",
        default="auto",
        help="prefmpc's pool score: auto (margin), ud (U x D^k), margin (U alone) or bald",
    )
    parser.add_argument(
        "--qs-x0",
        default="auto",
        help="prefmpc's query-synthesis state: auto (uncertain), farthest (eq:greedy_dist), "
        "uniform or uncertain (by expected information gain)",
    )
    parser.add_argument("--terminal", default="dare", help="prefmpc terminal cost: dare or learned")
    parser.add_argument(
        "--rho-rule",
        default="scaled",
        help="prefmpc regularization weight: scaled (rho-scale x the features' mean square) or "
        "cv (cross-validated log-likelihood of the labels)",
    )
    parser.add_argument(
        "--rho-scale", type=float, default=3e-5, help="rho / mean squared feature difference"
    )
    parser.add_argument(
        "--diagonal",
        action="store_true",
        help="learn diagonal Q, R, P (an option to compare; the paper learns full matrices)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="worker processes (default: os.cpu_count(); 1 = in this process)",
    )
    parser.add_argument("--controllers", type=int, default=10, help="|C^0|")
    parser.add_argument("--initial-size", type=int, default=20, help="|D^0| (labeled pairs)")
    parser.add_argument("--pool-size", type=int, default=280, help="unlabeled pool pairs")
    parser.add_argument("--eval-states", type=int, default=10, help="evaluation states")
    parser.add_argument("--test-states", type=int, default=200, help="held-out test states")
    parser.add_argument(
        "--curve-states",
        type=int,
        default=50,
        help="the first this many test states evaluate every theta^k (test curves, labels to "
        "a target)",
    )
    parser.add_argument("--batch", type=int, default=1, help="labels per AL iteration (n_k)")
    parser.add_argument("--horizon", type=int, default=30, help="MPC prediction horizon")
    parser.add_argument("--steps", type=int, default=30, help="closed-loop steps N")
    parser.add_argument("--plant", default="oscillating_masses", help="plant name or YAML")
    parser.add_argument("--adam-steps", type=int, default=1000, help="Adam steps per fit")
    parser.add_argument("--lbfgs-maxiter", type=int, default=500, help="L-BFGS-B iterations")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    """Run the experiment, write DIR/results.json, DIR/tables.md and the figures."""
    from prefmpc_learner import experiment_config as ex
    from prefmpc_learner.distances import DIVERSITY_VARIANTS
    from prefmpc_learner.experiment import run_experiment
    from prefmpc_learner.problem import RECIPES, ALConfig
    from prefmpc_learner.strategies import STRATEGIES

    try:
        config = ex.ExperimentConfig(
            seeds=ex.parse_seeds(args.seeds),
            recipes=ex.parse_list(args.recipes, RECIPES, "recipes"),
            strategies=ex.parse_list(args.strategies, STRATEGIES, "strategies"),
            diversity=ex.parse_list(args.diversity, DIVERSITY_VARIANTS, "diversity variants"),
            flip_probs=ex.parse_floats(args.flip_probs, "flip probabilities"),
            beta=args.beta,
            n_test=args.test_states,
            n_curve=args.curve_states,
            plant=args.plant,
            al=ALConfig(
                n_controllers=args.controllers,
                n_initial=args.initial_size,
                n_pool=args.pool_size,
                n_eval=args.eval_states,
                iterations=args.iterations,
                n_k=args.batch,
                horizon=args.horizon,
                n_steps=args.steps,
                diagonal=args.diagonal,
                adam_steps=args.adam_steps,
                lbfgs_maxiter=args.lbfgs_maxiter,
                recipe="prefmpc",  # the options below are prefmpc's; see ExperimentConfig
                acquisition=args.acquisition,
                qs_x0=args.qs_x0,
                terminal=args.terminal,
                rho_rule=args.rho_rule,
                rho_scale=args.rho_scale,
            ),
        )
        if args.jobs is not None and args.jobs < 1:
            raise ValueError("--jobs must be >= 1")
        if min(args.controllers, args.initial_size, args.eval_states, args.iterations) < 0:
            raise ValueError("sizes must be non-negative")
        if args.controllers < 2 or args.initial_size < 1 or args.eval_states < 1:
            raise ValueError("need --controllers >= 2, --initial-size >= 1, --eval-states >= 1")
    except ValueError as exc:
        print(f"prefmpc experiment: error: {exc}", file=sys.stderr)
        return 2
    doc = run_experiment(config, args.jobs, progress=not args.no_progress, out=args.out)
    t = doc["timing"]
    print(
        f"wrote {args.out}/results.json, tables.md and figures: {len(config.seeds)} seeds, "
        f"{t['total_s']:.1f} s with {t['jobs']} job(s)"
    )
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="prefmpc experiment", description=__doc__)
    add_arguments(_parser)
    sys.exit(main(_parser.parse_args()))
