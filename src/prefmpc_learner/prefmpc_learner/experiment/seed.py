"""One seed of the experiment, loop by loop: each run's loop and the best C^0 are tasks of their
own (`run_loop`, `run_best_c0`), and `assemble_seed` joins a seed's finished tasks.

Documented choices:

- Every task rebuilds its seed's data (`SeedData`: the `Problem`, the loop streams and the test
  states) from the seed alone; that costs milliseconds, and it is the data every other task of
  the seed builds, so a task can run on any worker, in any order, or again after a kill.
- Random streams of seed s: ``rng = default_rng(s)``; `split_generators` gives the problem's
  generator and one loop generator per strategy exactly as `run_direct`; every run of a
  strategy (each recipe, D^k variant, noise level and oracle) starts from a fresh copy of that
  strategy's generator, so runs of one seed are paired. The test states are
  ``plant.sample_x0(rng.spawn(1)[0], n_test)`` (a third child, independent of the rest). A run's
  oracle (`registries.LABELLERS`, with the person model of ``beta`` and the run's flip
  probability) draws from ``default_rng([s, crc32(run name)])``.
- An oracle that fails (raises, answers no label, hangs) stops its run: the run's entry holds
  the ``error`` and the answers it had (``answered``), the other runs go on.
- A run answered by a scored taste is also measured by it (`taste_measure`: ``"taste"``); the
  best C^0 task measures every C^0 member by each taste, and each taste's ceiling (found once
  for the sweep) on the seed's test states.
- Trajectories come from the batched exact closed loop (`BatchSimulator`), which equals the
  per-step MPC to ~1e-9 where both certify; a member's trajectory does not depend on the other
  members of its batch (`prefmpc_mpc.batch`), so a loop computes the same trajectories whether
  or not another loop of the seed simulated them first. ``fallbacks`` counts the members
  re-simulated with the per-step MPC, each C^0 trajectory once per oracle and noise level (as
  when those loops shared one trajectory cache), plus the scoring's.
- Best C^0: the C^0 member with the smallest max settling time on the evaluation states
  (never the test states), ties to the smaller mean, then to the lower index.
- Every theta^k of every run is also simulated from the first ``n_curve`` test states
  (``test_curve``: mean settling and unsettled count per iteration): the labels-to-target table
  and the figure of test settling against labels come from it (a subset: the learned thetas of
  the paper's recipe under label noise make QPs that cost up to 10x more to solve). Only the
  final theta is used for the headline numbers; nothing on the test states feeds back into
  learning or selection.
- ``timing["loop"][run]``: the wall time of the run's loop alone (its simulations, labels and
  fits), for the wall time per label.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment.config import BEST_C0, ExperimentConfig, Run
from prefmpc_learner.experiment.evaluation import Scorer, metrics_block
from prefmpc_learner.experiment.intervals import LABEL_MARKS
from prefmpc_learner.experiment.stats import compare_to_full
from prefmpc_learner.experiment.taste_measure import TasteScorer, exact_tastes
from prefmpc_learner.jsonio import reread
from prefmpc_learner.labellers.calls import GuardedLabeller, LabellerError
from prefmpc_learner.loop.drive import BatchSimulator, drive, labeller_of
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import LoopStreams, Problem, split_generators
from prefmpc_learner.loop.requests import IterationRecord
from prefmpc_mpc.theta import Theta

__all__ = [
    "SeedData",
    "assemble_seed",
    "best_c0_by_taste",
    "failed_run",
    "run_best_c0",
    "run_loop",
    "run_seed",
    "run_taste_block",
    "seed_data",
]


@dataclass(frozen=True, eq=False)
class SeedData:
    """What every task of a seed shares, rebuilt by each from the seed (`seed_data`)."""

    seed: int
    plant: Any
    al: ALConfig
    problem: Problem
    streams: LoopStreams
    test_x0: np.ndarray

    def scorer(self) -> Scorer:
        sizes = self.al.sizes
        return Scorer(self.plant, sizes.horizon, sizes.n_steps, self.problem.C, sizes.eps)

    def taste_scorer(self, config: ExperimentConfig, oracles: Sequence[str]) -> TasteScorer:
        """The exact scores of the scored tastes among ``oracles`` (`taste_measure`)."""
        tastes = exact_tastes(oracles, self.plant, self.al, config.oracle_options)
        return TasteScorer(self.plant, self.al.sizes.horizon, self.al.sizes.n_steps, tastes)


def seed_data(config: ExperimentConfig, seed: int) -> SeedData:
    """The problem, loop streams and test states of ``seed`` (see the module docstring)."""
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(config.plant)
    al = config.al.replace(seed=int(seed))
    rng = np.random.default_rng(int(seed))
    problem, streams = split_generators(al, plant, rng)
    (g_test,) = rng.spawn(1)
    test_x0 = np.asarray(plant.sample_x0(g_test, config.n_test), dtype=float)
    return SeedData(int(seed), plant, al, problem, streams, test_x0)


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


def _guard(data: SeedData, config: ExperimentConfig, run: Run) -> GuardedLabeller:
    """The run's oracle, asked under the experiment's time limit."""
    rng = np.random.default_rng([data.seed, zlib.crc32(run.name.encode())])
    options = dict(config.oracle_options.get(run.oracle, {}))
    if config.beta is not None:
        options["beta"] = config.beta
    if run.flip_prob > 0.0:
        options["flip_prob"] = run.flip_prob
    oracle = labeller_of(run.oracle, data.plant, data.al, rng, options)
    return GuardedLabeller(oracle, run.oracle, config.oracle_timeout)


def run_loop(config: ExperimentConfig, seed: int, run: Run) -> dict[str, Any]:
    """The loop of ``run`` on ``seed``, its thetas scored on the test states.

    Returns ``{"block": the run's results.json entry ("vs_full" left None; `failed_run`'s if
    its oracle failed), "fallback_keys": the [controller, state] keys of the loop's
    trajectories that fell back, "fallbacks": the scoring's, "seconds": {"loop", "total"}}``;
    all but the seconds are a deterministic function of (config, seed, run).
    """
    t0 = time.perf_counter()
    data = seed_data(config, seed)
    sizes = data.al.sizes
    simulator = BatchSimulator(data.plant, sizes.horizon)
    score = data.scorer()
    cfg = run.al(data.al)
    loop_rng = np.random.default_rng(data.streams.seed_sequence(run.strategy))
    loop = make_loop(data.problem, run.strategy, cfg, loop_rng, run.name)
    try:
        res = drive(loop, simulator, _guard(data, config, run))
    except LabellerError as exc:
        block = failed_run(run, exc)
    else:
        final = res.final
        curve = [score(h.theta, data.test_x0[: config.n_curve]) for h in res.history[:-1]]
        k_test, u_test = score(final.theta, data.test_x0)
        curve.append((k_test[: config.n_curve], u_test[: config.n_curve]))
        block = {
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
                "unsettled": [int((k >= sizes.n_steps).sum()) for k, _ in curve],
            },
            "unstable_thetas": sum(not h.stability["stable"] for h in res.history),
            "final": {
                "eval": metrics_block(final.eval_settling, final.eval_max_u, sizes.n_steps),
                "test": metrics_block(k_test, u_test, sizes.n_steps),
                "vs_full": None,
            },
        }
        taste_score = data.taste_scorer(config, (run.oracle,))
        if run.oracle in taste_score.tastes:
            block["taste"] = run_taste_block(
                taste_score, run.oracle, res.history, data.test_x0, config.n_curve
            )
    loop_s = time.perf_counter() - t0  # a failed run's: up to its failure
    return {
        "block": block,
        "fallback_keys": sorted([list(key) for key in simulator.fallback_keys]),
        "fallbacks": score.fallbacks,
        "seconds": {"loop": loop_s, "total": time.perf_counter() - t0},
    }


def run_best_c0(
    config: ExperimentConfig, seed: int, ceilings: Mapping[str, Theta] | None = None
) -> dict[str, Any]:
    """The best C^0 of ``seed`` (chosen on the evaluation states), scored on the test states,
    by settling time and by each scored taste, and each taste's ``ceilings`` (by oracle) on the
    same states; returned as `run_loop` returns a run ("vs_full" left None), the ceilings'
    scores under ``"ceilings"`` (None without ceilings)."""
    t0 = time.perf_counter()
    data = seed_data(config, seed)
    score = data.scorer()
    taste_score = data.taste_scorer(config, config.oracles)
    problem, n_steps = data.problem, data.al.sizes.n_steps
    selection = {}
    eval_x0 = np.stack([problem.states[s] for s in problem.eval_states])
    for idx, (cid, theta) in enumerate(problem.controllers.items()):
        kappa, umax = score(theta, eval_x0)
        selection[cid] = (int(kappa.max()), float(kappa.mean()), idx, kappa, umax)
    best = min(selection, key=lambda c: selection[c][:3])
    k_test, u_test = score(problem.controllers[best], data.test_x0)
    block = {
        "controller_id": best,
        "theta": problem.controllers[best].to_dict(),
        "selection": {
            c: {"max_settling": v[0], "mean_settling": v[1]} for c, v in selection.items()
        },
        "final": {
            "eval": metrics_block(selection[best][3], selection[best][4], n_steps),
            "test": metrics_block(k_test, u_test, n_steps),
            "vs_full": None,
        },
    }
    if taste_score.tastes:
        block["tastes"] = best_c0_by_taste(
            taste_score, problem, eval_x0, data.test_x0, config.n_curve
        )
    scored = None
    if ceilings:
        scored = {}
        for oracle, theta in ceilings.items():
            if oracle in taste_score.tastes:
                scores = taste_score(theta, data.test_x0, oracle)[oracle]
                scored[oracle] = {
                    "test_mean": float(scores.mean()),
                    "curve_mean": float(scores[: config.n_curve].mean()),
                }
    seconds = time.perf_counter() - t0
    return {"block": block, "ceilings": scored, "fallback_keys": [], "fallbacks": score.fallbacks,
            "seconds": {"loop": seconds, "total": seconds}}  # fmt: skip


def _test(block: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    test = block["final"]["test"]
    return np.asarray(test["settling"]), np.asarray(test["max_u"], dtype=float)


def assemble_seed(config: ExperimentConfig, tasks: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """A seed's results.json entry, with its ``"timing"``, from its finished tasks
    (``tasks[run name]`` and ``tasks[BEST_C0]``, as `run_loop` and `run_best_c0` return them,
    `jsonio.reread`): each run against "full" of its own recipe, noise level and oracle, the
    best C^0 against each full."""
    runs = config.runs()
    blocks = {r.name: tasks[r.name]["block"] for r in runs}
    best_c0 = tasks[BEST_C0]["block"]
    done = [r for r in runs if "error" not in blocks[r.name]]
    fulls = {(r.recipe, r.flip_prob, r.oracle): r.name for r in done if r.strategy == "full"}
    for run in done:
        full = fulls.get((run.recipe, run.flip_prob, run.oracle))
        if full is not None and run.name != full:
            vs = compare_to_full(*_test(blocks[run.name]), *_test(blocks[full]))
            blocks[run.name]["final"]["vs_full"] = vs
    best_c0["vs_full"] = {
        full: compare_to_full(*_test(best_c0), *_test(blocks[full])) for full in fulls.values()
    }
    # each C^0 trajectory once per oracle and noise level, as when their loops shared a cache
    fell = {(r.oracle, r.flip_prob, *k) for r in runs for k in tasks[r.name]["fallback_keys"]}
    seconds = {name: t["seconds"] for name, t in tasks.items()}
    ceilings = tasks[BEST_C0].get("ceilings")
    return {
        "strategies": blocks,
        "best_c0": best_c0,
        "fallbacks": len(fell) + sum(t["fallbacks"] for t in tasks.values()),
        **({} if ceilings is None else {"ceilings": ceilings}),
        "timing": {
            **{r.name: seconds[r.name]["total"] for r in runs},
            BEST_C0: seconds[BEST_C0]["total"],
            "total": sum(s["total"] for s in seconds.values()),
            "loop": {r.name: seconds[r.name]["loop"] for r in done},
        },
    }


def run_seed(
    config: ExperimentConfig, seed: int, ceilings: Mapping[str, Theta] | None = None
) -> dict[str, Any]:
    """Every task of ``seed`` one after the other in this process, joined: the seed's
    results.json entry with its ``"timing"`` (the bench's one seed; a sweep runs the tasks on
    a cluster, `driver.run_experiment`)."""
    tasks = {r.name: reread(run_loop(config, seed, r)) for r in config.runs()}
    tasks[BEST_C0] = reread(run_best_c0(config, seed, ceilings))
    return assemble_seed(config, tasks)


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
