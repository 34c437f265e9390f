"""One seed of the experiment: every run on one shared `Problem`, every controller on test states.

Documented choices:

- Random streams of seed s: ``rng = default_rng(s)``; `split_generators` gives the problem's
  generator and one loop generator per strategy exactly as `run_direct`; every run of a
  strategy (each recipe, D^k variant and noise level) starts from a fresh copy of that
  strategy's generator, so runs of one seed are paired. The test states are
  ``plant.sample_x0(rng.spawn(1)[0], n_test)`` (a third child, independent of the rest). A run's
  oracle (`registries.LABELLERS`, with the person model of ``beta`` and the run's flip
  probability) draws from ``default_rng([s, crc32(run name)])``.
- An oracle that fails (raises, answers no label, hangs) stops its run: the run's entry holds
  the ``error`` and the answers it had (``answered``), the other runs go on.
- Trajectories come from the batched exact closed loop (`BatchSimulator`), which equals the
  per-step MPC to ~1e-9 where both certify; ``fallbacks`` counts members it re-simulated with
  the per-step MPC.
- Best C^0: the C^0 member with the smallest max settling time on the evaluation states
  (never the test states), ties to the smaller mean, then to the lower index.
- Every theta^k of every run is also simulated from the first ``n_curve`` test states
  (``test_curve``: mean settling and unsettled count per iteration): the labels-to-target table
  and the figure of test settling against labels come from it (a subset: the learned thetas of
  the paper's recipe under label noise make QPs that cost up to 10x more to solve). Only the
  final theta is used for the headline numbers; nothing on the test states feeds back into
  learning or selection.
- ``timing["loop"][run]``: the wall time of the run's loop alone (its simulations, labels and
  fits; the trajectories another run of the seed already made are cached), for the wall time
  per label.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from prefmpc_learner.experiment.config import BEST_C0, ExperimentConfig, Run
from prefmpc_learner.experiment.evaluation import Scorer, metrics_block
from prefmpc_learner.experiment.intervals import LABEL_MARKS
from prefmpc_learner.experiment.stats import compare_to_full
from prefmpc_learner.experiment.taste_measure import TasteScorer, exact_tastes
from prefmpc_learner.labellers.calls import GuardedLabeller, LabellerError
from prefmpc_learner.loop.drive import BatchSimulator, drive, labeller_of
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import Problem, split_generators
from prefmpc_learner.loop.requests import IterationRecord
from prefmpc_mpc.theta import Theta

__all__ = ["failed_run", "run_seed"]


def failed_run(run: Run, error: LabellerError) -> dict[str, Any]:
    """The entry of a run its oracle stopped: the error and every answer it had given."""
    partial = error.partial
    answered = [] if partial is None else [
        {"pair": pid, "first": list(partial.pairs[pid][0]), "second": list(partial.pairs[pid][1]),
         "label": label}
        for pid, label in sorted(partial.labels.items())
    ]  # fmt: skip
    return {"recipe": run.recipe, "strategy": run.strategy, "flip_prob": run.flip_prob,
            "oracle": run.oracle, "error": str(error), "answered": answered}  # fmt: skip


def run_seed(
    config: ExperimentConfig,
    seed: int,
    progress: Callable[[str], None] | None = None,
    ceilings: Mapping[str, Theta] | None = None,
) -> dict[str, Any]:
    """Run every run of ``config`` and the best C^0 for one seed; evaluate on the test states.

    Returns ``{"strategies": {name: run}, "best_c0": {...}, "timing": {...}}`` (the schema in
    docs/experiment.md); everything but ``"timing"`` is a deterministic function of (config,
    seed). A run answered by a scored taste is also measured by it (`taste_measure`), with the
    tastes' ``ceilings`` (by oracle) when given.
    """
    t_seed = time.perf_counter()
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    al = config.al.replace(seed=int(seed))
    rng = np.random.default_rng(int(seed))
    problem, loop_rngs = split_generators(al, plant, rng)
    (g_test,) = rng.spawn(1)
    test_x0 = np.asarray(plant.sample_x0(g_test, config.n_test), dtype=float)
    simulator = BatchSimulator(plant, al.sizes.horizon)
    score = Scorer(plant, al.sizes.horizon, al.sizes.n_steps, problem.C, al.sizes.eps)
    tastes = exact_tastes(config.oracles, plant, al, config.oracle_options)
    taste_score = TasteScorer(plant, al.sizes.horizon, al.sizes.n_steps, tastes)
    caches: dict[tuple[str, float], dict] = {}
    runs: dict[str, dict[str, Any]] = {}
    timing: dict[str, Any] = {}
    loop_s: dict[str, float] = {}
    tests: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    for run in config.runs():
        t0 = time.perf_counter()
        oracle_rng = np.random.default_rng([int(seed), zlib.crc32(run.name.encode())])
        options = dict(config.oracle_options.get(run.oracle, {}))
        if config.beta is not None:
            options["beta"] = config.beta
        if run.flip_prob > 0.0:
            options["flip_prob"] = run.flip_prob
        oracle = labeller_of(run.oracle, plant, al, oracle_rng, options)
        guard = GuardedLabeller(oracle, run.oracle, config.oracle_timeout)
        loop_rng = np.random.default_rng(loop_rngs.seed_sequence(run.strategy))
        cfg = run.al(al)
        loop = make_loop(problem, run.strategy, cfg, loop_rng, run.name)
        try:
            res = drive(loop, simulator, guard, caches.setdefault((run.oracle, run.flip_prob), {}))
        except LabellerError as exc:
            runs[run.name] = failed_run(run, exc)
            if progress is not None:
                progress(run.name)
            continue
        loop_s[run.name] = time.perf_counter() - t0
        final = res.final
        curve = [score(h.theta, test_x0[: config.n_curve]) for h in res.history[:-1]]
        tests[run.name] = score(final.theta, test_x0)
        k_test, u_test = tests[run.name]
        curve.append((k_test[: config.n_curve], u_test[: config.n_curve]))
        runs[run.name] = {
            "recipe": run.recipe,
            "strategy": run.strategy,
            "diversity": run.diversity
            if run.strategy == "pool" and cfg.query.acquisition == "ud"
            else None,
            "flip_prob": run.flip_prob,
            "oracle": run.oracle,
            "n_labels": final.n_labels,
            "controller_id": final.controller_id,
            "theta": final.theta.to_dict(),
            "history": [h.as_dict() for h in res.history],
            "test_curve": {
                "n_labels": [h.n_labels for h in res.history],
                "mean_settling": [float(k.mean()) for k, _ in curve],
                "unsettled": [int((k >= al.sizes.n_steps).sum()) for k, _ in curve],
            },
            "unstable_thetas": sum(not h.stability["stable"] for h in res.history),
            "final": {
                "eval": metrics_block(final.eval_settling, final.eval_max_u, al.sizes.n_steps),
                "test": metrics_block(*tests[run.name], al.sizes.n_steps),
                "vs_full": None,
            },
        }
        if run.oracle in tastes:
            runs[run.name]["taste"] = run_taste_block(
                taste_score, run.oracle, res.history, test_x0, config.n_curve
            )
        timing[run.name] = time.perf_counter() - t0
        if progress is not None:
            progress(run.name)

    t0 = time.perf_counter()
    selection = {}
    eval_x0 = np.stack([problem.states[s] for s in problem.eval_states])
    for idx, (cid, theta) in enumerate(problem.controllers.items()):
        kappa, umax = score(theta, eval_x0)
        selection[cid] = (int(kappa.max()), float(kappa.mean()), idx, kappa, umax)
    best = min(selection, key=lambda c: selection[c][:3])
    tests[BEST_C0] = score(problem.controllers[best], test_x0)
    best_c0 = {
        "controller_id": best,
        "theta": problem.controllers[best].to_dict(),
        "selection": {
            c: {"max_settling": v[0], "mean_settling": v[1]} for c, v in selection.items()
        },
        "final": {
            "eval": metrics_block(selection[best][3], selection[best][4], al.sizes.n_steps),
            "test": metrics_block(*tests[BEST_C0], al.sizes.n_steps),
            "vs_full": None,
        },
    }
    if tastes:
        best_c0["tastes"] = best_c0_by_taste(taste_score, problem, eval_x0, test_x0, config.n_curve)
    timing[BEST_C0] = time.perf_counter() - t0
    if progress is not None:
        progress(BEST_C0)

    # each run against "full" of its own recipe, noise level and oracle; best C^0 against each
    done = [r for r in config.runs() if r.name in tests]
    fulls = {(r.recipe, r.flip_prob, r.oracle): r.name for r in done if r.strategy == "full"}
    for run in done:
        full = fulls.get((run.recipe, run.flip_prob, run.oracle))
        if full is not None and run.name != full:
            runs[run.name]["final"]["vs_full"] = compare_to_full(*tests[run.name], *tests[full])
    best_c0["vs_full"] = {
        full: compare_to_full(*tests[BEST_C0], *tests[full]) for full in fulls.values()
    }
    timing["total"] = time.perf_counter() - t_seed
    timing["loop"] = loop_s
    out: dict[str, Any] = {
        "strategies": runs,
        "best_c0": best_c0,
        "fallbacks": simulator.fallbacks + score.fallbacks,
    }
    if ceilings:
        out["ceilings"] = {}
        for name, theta in ceilings.items():
            if name in tastes:
                scores = taste_score(theta, test_x0, name)[name]
                out["ceilings"][name] = {
                    "test_mean": float(scores.mean()),
                    "curve_mean": float(scores[: config.n_curve].mean()),
                }
    out["timing"] = timing
    return out


def run_taste_block(
    scorer: TasteScorer,
    oracle: str,
    history: Sequence[IterationRecord],
    test_x0: np.ndarray,
    n_curve: int,
) -> dict[str, Any]:
    """A run by its own taste: the final MPC's and each label mark's mean score on the test
    states, every theta^k's on the curve states (the test states' first ``n_curve``)."""
    marks = {}
    for mark in LABEL_MARKS:
        entry = next((h for h in history if h.n_labels == mark), None)
        if entry is not None and entry is not history[-1]:
            marks[str(mark)] = float(scorer(entry.theta, test_x0, oracle)[oracle].mean())
    final = scorer(history[-1].theta, test_x0, oracle)[oracle]
    if history[-1].n_labels in LABEL_MARKS:
        marks[str(history[-1].n_labels)] = float(final.mean())
    curve = [float(scorer(h.theta, test_x0[:n_curve], oracle)[oracle].mean())
             for h in history[:-1]]  # fmt: skip
    return {
        "final_test": float(final.mean()),
        "marks": marks,
        "curve": [*curve, float(final[:n_curve].mean())],
    }


def best_c0_by_taste(
    scorer: TasteScorer, problem: Problem, eval_x0: np.ndarray, test_x0: np.ndarray, n_curve: int
) -> dict[str, Any]:
    """Per taste, the C^0 member of the best mean score on the evaluation states (ties to the
    lower index), with its mean scores on the test and the curve states, and every member's
    on the test states (their median: a typical random controller)."""
    ids = list(problem.controllers)
    on_eval = {c: scorer(problem.controllers[c], eval_x0) for c in ids}
    on_test = {c: scorer(problem.controllers[c], test_x0) for c in ids}
    out = {}
    for oracle in scorer.tastes:
        best = min(ids, key=lambda c: float(on_eval[c][oracle].mean()))  # the first minimum
        out[oracle] = {
            "controller_id": best,
            "eval_mean": float(on_eval[best][oracle].mean()),
            "test_mean": float(on_test[best][oracle].mean()),
            "curve_mean": float(on_test[best][oracle][:n_curve].mean()),
            "c0_test_means": {c: float(on_test[c][oracle].mean()) for c in ids},
        }
    return out
