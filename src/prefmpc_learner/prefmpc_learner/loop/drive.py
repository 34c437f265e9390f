"""Driving AL loops without ROS: a simulator answers the loop's trajectories, a labeller its labels.

Two simulators answer a `SimulateRequest`, grouped by controller: `StepSimulator`, the per-step
MPC (OSQP every tick, exactly the graph's MPC node, so `run_direct` equals a graph run bit for
bit), and `BatchSimulator`, the batched exact closed loop (`prefmpc_mpc.batch`), the fast path
of the experiment; both give the same trajectories to ~1e-9 wherever both certify the QP.
The labeller (the "oracle") is any `labellers.protocol.Labeller`, asked through
`labellers.calls.GuardedLabeller`: one that fails stops the run with a `LabellerError` that
keeps the answers given.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict, defaultdict
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from prefmpc_learner.blas import one_blas_thread
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.labellers.build import make_labeller
from prefmpc_learner.labellers.calls import DEFAULT_TIMEOUT, GuardedLabeller, LabellerError
from prefmpc_learner.labellers.protocol import Labeller, LabellerContext
from prefmpc_learner.loop.al_loop import ALLoop
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import TrajKey, split_generators
from prefmpc_learner.loop.requests import ALResult, SimTask, SimulateRequest
from prefmpc_learner.trajectory import Trajectory, simulate, simulate_batch

if TYPE_CHECKING:  # as in `trajectory`: the batch (and OSQP) loads with the first simulation
    from prefmpc_mpc.batch import BatchMPC
    from prefmpc_mpc.theta import Theta

__all__ = ["BatchSimulator", "Simulator", "StepSimulator", "drive", "labeller_of", "run_direct"]


class Simulator(Protocol):
    def __call__(self, tasks: Sequence[SimTask]) -> dict[TrajKey, Trajectory]: ...


class StepSimulator:
    """Tasks one by one through one MPC (``set_theta`` per controller, sorted by key)."""

    def __init__(self, plant: Any, controller: Any) -> None:
        self.plant = plant
        self.controller = controller

    def __call__(self, tasks: Sequence[SimTask]) -> dict[TrajKey, Trajectory]:
        out, current = {}, None
        for task in sorted(tasks, key=lambda t: t.key):
            if current != task.key[0]:
                self.controller.set_theta(task.theta)
                current = task.key[0]
            out[task.key] = simulate(
                self.plant,
                self.controller,
                task.x0,
                task.n_steps,
                name=task.key[0],
            )
        return out


KEPT_BATCH_MPCS = 32
"""Controllers whose `BatchMPC` (and its cache of active sets) a `BatchSimulator` keeps: the C^0
controllers and learned thetas that query synthesis runs again each iteration from new states
(a few MB each at most)."""


class BatchSimulator:
    """All tasks of one controller in one batched closed loop; counts the fallbacks (and keeps
    their keys, ``fallback_keys``). The
    `BatchMPC`s of the last ``KEPT_BATCH_MPCS`` thetas are kept (matched by identity), so a
    controller simulated again reuses its active sets; the trajectories do not depend on it."""

    def __init__(self, plant: Any, horizon: int) -> None:
        self.plant = plant
        self.horizon = int(horizon)
        self.fallbacks = 0
        self.fallback_keys: set[TrajKey] = set()
        self._mpcs: OrderedDict[int, tuple[Theta, BatchMPC]] = OrderedDict()

    def _mpc(self, theta: Theta) -> BatchMPC:
        from prefmpc_mpc.batch import BatchMPC

        kept = self._mpcs.pop(id(theta), None)
        if kept is None or kept[0] is not theta:
            kept = (theta, BatchMPC(self.plant, theta, self.horizon))
        self._mpcs[id(theta)] = kept
        while len(self._mpcs) > KEPT_BATCH_MPCS:
            self._mpcs.popitem(last=False)
        return kept[1]

    def __call__(self, tasks: Sequence[SimTask]) -> dict[TrajKey, Trajectory]:
        groups: dict[tuple[str, int], list[SimTask]] = defaultdict(list)
        for task in tasks:
            groups[(task.key[0], task.n_steps)].append(task)
        out = {}
        with one_blas_thread():
            for (cid, n_steps), group in sorted(groups.items()):
                batch = simulate_batch(
                    self.plant,
                    group[0].theta,
                    np.stack([t.x0 for t in group]),
                    n_steps,
                    horizon=self.horizon,
                    name=cid,
                    mpc=self._mpc(group[0].theta),
                )
                self.fallbacks += batch.n_fallback
                self.fallback_keys.update(
                    t.key for t, fell in zip(group, batch.fallback.tolist(), strict=True) if fell
                )
                out.update({t.key: tr for t, tr in zip(group, batch.trajectories, strict=True)})
        return out


def drive(
    loop: ALLoop,
    simulator: Simulator,
    oracle: Labeller | GuardedLabeller,
    cache: dict[TrajKey, Trajectory] | None = None,
) -> ALResult:
    """Run ``loop`` to the end with ``simulator`` and the labeller ``oracle`` (asked through a
    `GuardedLabeller` of the default time limit unless it is one).

    Trajectories are cached by key in ``cache`` (shared across loops of one `Problem`). A
    labeller that fails raises `LabellerError` with ``partial``, the loop's result so far.
    """
    cache = {} if cache is None else cache
    guard = oracle if isinstance(oracle, GuardedLabeller) else GuardedLabeller(oracle)
    while (request := loop.next_request()) is not None:
        if isinstance(request, SimulateRequest):
            missing = [t for t in request.tasks if t.key not in cache]
            if missing:
                cache.update(simulator(missing))
            for task in request.tasks:
                loop.tell_trajectory(task.key, cache[task.key])
        else:
            for pair in request.tasks:
                query = f"pair {pair.pair_id} ({pair.first} vs {pair.second}) of {loop.name}"
                try:
                    label = guard.ask(
                        loop.trajectory(pair.first), loop.trajectory(pair.second), query
                    )
                except LabellerError as exc:
                    exc.partial = loop.result()
                    raise
                loop.tell_label(pair.pair_id, label)
    return loop.result()


def labeller_of(
    spec: str | Labeller,
    plant: Any,
    config: ALConfig,
    rng: np.random.Generator,
    options: Mapping[str, Any] | None = None,
) -> Labeller:
    """The labeller ``spec`` (a name of `registries.LABELLERS`, an import path or a labeller)
    on ``plant`` with the config's eps and steps, its random answers from ``rng``."""
    context = LabellerContext(plant, config.sizes.eps, config.sizes.n_steps, rng, options or {})
    return make_labeller(spec, context)


def run_direct(
    config: ALConfig,
    plant: Any,
    rng: np.random.Generator | None = None,
    *,
    simulator: Simulator | None = None,
    oracle: str | Labeller = "paper",
    oracle_options: Mapping[str, Any] | None = None,
    oracle_timeout: float | None = DEFAULT_TIMEOUT,
) -> dict[str, ALResult]:
    """Run every strategy of ``config.sizes.strategies`` on one shared `Problem`, without ROS.

    Args:
        config: experiment sizes and settings.
        plant: a `prefmpc_plant.model.LinearPlant`-like object.
        rng: generator of the whole run (default ``default_rng(config.sizes.seed)``), split by
            `split_generators`, so a strategy's numbers do not depend on which others run.
        simulator: default `StepSimulator` with the project's MPC (``config.sizes.horizon``): the
            graph's own controller, so a graph run equals this one bit for bit.
        oracle: who answers: a labeller name (`registries.LABELLERS`; default the paper's
            Pi_kappa with ``config.sizes.eps``), an import path ``package.module:factory`` (one
            labeller per strategy, its random answers from ``default_rng([seed,
            crc32(strategy)])``) or a labeller object (shared by the strategies).
        oracle_options: the labeller's options (a name or path only).
        oracle_timeout: seconds per answer (None: no limit).

    Raises:
        LabellerError: the labeller failed; the runs that finished are its ``finished``, the
            answers of the stopped one its ``partial``.
    """
    rng = np.random.default_rng(config.sizes.seed) if rng is None else rng
    problem, loop_rngs = split_generators(config, plant, rng)
    if simulator is None:
        from prefmpc_mpc.mpc import MPC

        mpc = MPC(plant, next(iter(problem.controllers.values())), horizon=config.sizes.horizon)
        simulator = StepSimulator(plant, mpc)
    cache: dict[TrajKey, Trajectory] = {}
    results: dict[str, ALResult] = {}
    for s in config.sizes.strategies:
        oracle_rng = np.random.default_rng([config.sizes.seed, zlib.crc32(s.encode())])
        labeller = labeller_of(oracle, plant, config, oracle_rng, oracle_options)
        name = oracle if isinstance(oracle, str) else None
        guard = GuardedLabeller(labeller, name, oracle_timeout)
        try:
            results[s] = drive(make_loop(problem, s, config, loop_rngs[s]), simulator, guard, cache)
        except LabellerError as exc:
            exc.finished = dict(results)
            raise
    return results
