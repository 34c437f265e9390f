"""Driving AL loops without ROS: a simulator answers the loop's trajectories, an oracle its labels.

Two simulators answer a `SimulateRequest`, grouped by controller: `StepSimulator`, the per-step
MPC (OSQP every tick, exactly the graph's MPC node, so `run_direct` equals a graph run bit for
bit), and `BatchSimulator`, the batched exact closed loop (`prefmpc_mpc.batch`), the fast path
of the experiment; both give the same trajectories to ~1e-9 wherever both certify the QP.
"""

from __future__ import annotations

from collections import OrderedDict, defaultdict
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from prefmpc_learner.blas import one_blas_thread
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.al_loop import ALLoop
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import TrajKey, split_generators
from prefmpc_learner.loop.requests import ALResult, SimTask, SimulateRequest
from prefmpc_learner.trajectory import Trajectory, simulate, simulate_batch

if TYPE_CHECKING:  # as in `trajectory`: the batch (and OSQP) loads with the first simulation
    from prefmpc_mpc.batch import BatchMPC
    from prefmpc_mpc.theta import Theta

__all__ = ["BatchSimulator", "Simulator", "StepSimulator", "drive", "run_direct"]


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
    """All tasks of one controller in one batched closed loop; counts the fallbacks. The
    `BatchMPC`s of the last ``KEPT_BATCH_MPCS`` thetas are kept (matched by identity), so a
    controller simulated again reuses its active sets; the trajectories do not depend on it."""

    def __init__(self, plant: Any, horizon: int) -> None:
        self.plant = plant
        self.horizon = int(horizon)
        self.fallbacks = 0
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
                out.update({t.key: tr for t, tr in zip(group, batch.trajectories, strict=True)})
        return out


def drive(
    loop: ALLoop,
    simulator: Simulator,
    oracle: PreferenceFunction,
    cache: dict[TrajKey, Trajectory] | None = None,
) -> ALResult:
    """Run ``loop`` to the end with ``simulator`` and ``oracle``.

    Trajectories are cached by key in ``cache`` (shared across loops of one `Problem`).
    """
    cache = {} if cache is None else cache
    while (request := loop.next_request()) is not None:
        if isinstance(request, SimulateRequest):
            missing = [t for t in request.tasks if t.key not in cache]
            if missing:
                cache.update(simulator(missing))
            for task in request.tasks:
                loop.tell_trajectory(task.key, cache[task.key])
        else:
            for pair in request.tasks:
                label = oracle.compare(loop.trajectory(pair.first), loop.trajectory(pair.second))
                loop.tell_label(pair.pair_id, label)
    return loop.result()


def run_direct(
    config: ALConfig,
    plant: Any,
    rng: np.random.Generator | None = None,
    *,
    simulator: Simulator | None = None,
    oracle: PreferenceFunction | None = None,
) -> dict[str, ALResult]:
    """Run every strategy of ``config.sizes.strategies`` on one shared `Problem`, without ROS.

    Args:
        config: experiment sizes and settings.
        plant: a `prefmpc_plant.model.LinearPlant`-like object.
        rng: generator of the whole run (default ``default_rng(config.sizes.seed)``), split by
            `split_generators`, so a strategy's numbers do not depend on which others run.
        simulator: default `StepSimulator` with the project's MPC (``config.sizes.horizon``): the
            graph's own controller, so a graph run equals this one bit for bit.
        oracle: labeller (default: the paper's Pi_kappa with ``config.sizes.eps``).
    """
    rng = np.random.default_rng(config.sizes.seed) if rng is None else rng
    problem, loop_rngs = split_generators(config, plant, rng)
    if simulator is None:
        from prefmpc_mpc.mpc import MPC

        mpc = MPC(plant, next(iter(problem.controllers.values())), horizon=config.sizes.horizon)
        simulator = StepSimulator(plant, mpc)
    oracle = PreferenceFunction(problem.C, config.sizes.eps) if oracle is None else oracle
    cache: dict[TrajKey, Trajectory] = {}
    return {
        s: drive(make_loop(problem, s, config, loop_rngs[s]), simulator, oracle, cache)
        for s in config.sizes.strategies
    }
