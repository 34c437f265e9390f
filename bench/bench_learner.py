"""Benchmarks of prefmpc_learner: training at 40 and 300 labels, one AL iteration per strategy,
the time per label of the peers (GLISp, preference BO).

Run ``python bench/bench_learner.py`` (PYTHONPATH with the three src/ packages). Every function
returns a dict of figures (seconds unless named otherwise); the machine is shared and noisy, so
each figure is the median of a few repetitions.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.optimize import minimize
from timing import median_time

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.fit.surrogate import Layout, PreferenceSurrogate, features, params_to_weights
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.al_loop import ALLoop
from prefmpc_learner.loop.drive import BatchSimulator, run_direct
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import make_problem
from prefmpc_learner.loop.requests import LabelRequest
from prefmpc_learner.registries import STRATEGIES
from prefmpc_learner.trajectory import simulate
from prefmpc_mpc.mpc import MPC
from prefmpc_plant.model import oscillating_masses


def _dataset(n: int, seed: int = 0):
    """n labeled pairs of the paper's setup (C^0 controllers, uniform x0), as features."""
    plant = oscillating_masses()
    cfg = ALConfig.flat(n_initial=n, n_pool=0)
    problem = make_problem(cfg, plant, np.random.default_rng(seed))
    mpc = MPC(plant, problem.controllers["c0"], horizon=cfg.sizes.horizon)
    oracle = PreferenceFunction(plant.C)
    fT, fS, y = [], [], []
    for (ca, sa), (cb, sb) in problem.initial_pairs:
        mpc.set_theta(problem.controllers[ca])
        a = simulate(plant, mpc, problem.states[sa], cfg.sizes.n_steps)
        mpc.set_theta(problem.controllers[cb])
        b = simulate(plant, mpc, problem.states[sb], cfg.sizes.n_steps)
        fT.append(features(a))
        fS.append(features(b))
        y.append(oracle(a, b))
    return np.array(fT), np.array(fS), np.array(y, dtype=float)


def _numpy_fit(fT, fS, y, p0, reg=1e-4, steps=1000, lr=1e-3, b1=0.9, b2=0.999):
    """Baseline: the same training without JAX/jit (numpy objective, Python Adam loop)."""
    layout = Layout(6, 2)
    G = fS - fT
    blocks = []  # (parameter slice, weight slice, n, tril rows, tril cols)
    p_off = w_off = 0
    for n in (6, 2, 6):
        r, c = np.tril_indices(n)
        blocks.append((slice(p_off, p_off + r.size), slice(w_off, w_off + n * n), n, r, c))
        p_off += r.size
        w_off += n * n

    def fun(p):
        z = G @ params_to_weights(p, layout)
        loss = reg * p @ p + np.mean(y * np.logaddexp(0, -z) + (1 - y) * np.logaddexp(0, z))
        dw = G.T @ ((1.0 / (1.0 + np.exp(-z)) - y) / y.size)  # d mean CE / d w
        grad = 2 * reg * p
        for ps, ws, n, r, c in blocks:  # d <W, L L'> / d L = (W + W') L
            L = np.zeros((n, n))
            L[r, c] = p[ps]
            W = dw[ws].reshape(n, n)
            grad[ps] += ((W + W.T) @ L)[r, c]
        return loss, grad

    p, m, v = p0.copy(), np.zeros_like(p0), np.zeros_like(p0)
    for t in range(1, steps + 1):
        _, g = fun(p)
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * g * g
        p = p - lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + 1e-8)
    res = minimize(fun, p, jac=True, method="L-BFGS-B", options={"maxiter": 500, "gtol": 1e-3})
    return res.fun


def bench_training() -> dict[str, float]:
    """One training (1000 Adam steps + L-BFGS-B) at 40 and 300 labels, jit vs numpy baseline.

    Both start from the same point (every factor entry 1); ``*_loss_gap`` is the difference of
    the final objectives (jit minus baseline).
    """
    out: dict[str, float] = {}
    for n in (40, 300):
        fT, fS, y = _dataset(n)
        init = np.ones(Layout(6, 2).n_params)
        model = PreferenceSurrogate()
        t0 = time.perf_counter()
        model.fit(fT, fS, y, init=init)
        out[f"train_{n}_first_call_incl_compile"] = time.perf_counter() - t0
        jit_t = median_time(lambda: model.fit(fT, fS, y, init=init))  # noqa: B023
        base_loss = [0.0]

        def baseline(fT=fT, fS=fS, y=y, init=init, base_loss=base_loss):
            base_loss[0] = _numpy_fit(fT, fS, y, init)

        base_t = median_time(baseline, repeats=1)
        out[f"train_{n}_jit"] = jit_t
        out[f"train_{n}_numpy_baseline"] = base_t
        out[f"train_{n}_speedup_x"] = base_t / jit_t
        out[f"train_{n}_loss_gap"] = model.loss_ - base_loss[0]
    return out


def bench_certified_fit() -> dict[str, float]:
    """prefmpc's fitting work of one iteration at 40 and 300 labels: the fit at the scaled rho
    and its 16 bootstrap fits (the bagged theta, the posterior) in one `diagonal_fit.fit_many`
    call, as `recipes.fit_prefmpc` makes it, against the same 17 problems solved one by one by
    CVXPY + Clarabel (the baseline)."""
    import cvxpy as cp

    from prefmpc_learner.fit.diagonal_fit import diagonal_columns, fit_many
    from prefmpc_learner.fit.prefmpc_fit import scaled_rho

    out: dict[str, float] = {}
    config = ALConfig()
    rng = np.random.default_rng(0)
    for n in (40, 300):
        fT, fS, y = _dataset(n)
        rho = scaled_rho(config.fit, fT, fS, nu=2)
        boot = rng.multinomial(n, np.full(n, 1.0 / n), size=config.fit.ensemble).astype(float)
        W = np.vstack([np.ones((1, n)), boot])
        fit_many(fT, fS, y, W, rho, nu=2)  # warm-up
        fits = []
        out[f"certified_{n}_numpy"] = median_time(
            lambda: fits.append(fit_many(fT, fS, y, W, rho, nu=2))  # noqa: B023
        )
        out[f"certified_{n}_worst_rel_gap"] = max(f.rel_gap for f in fits[-1])
        out[f"certified_{n}_max_steps"] = max(f.steps for f in fits[-1])
        G = (fS - fT)[:, diagonal_columns(6, 2)]

        def clarabel(G=G, y=y, W=W, rho=rho):
            for s in W:
                d = cp.Variable(G.shape[1], nonneg=True)
                z = G @ d
                loss = cp.sum(cp.multiply(s, cp.logistic(z) - cp.multiply(y, z))) / s.sum()
                cp.Problem(cp.Minimize(loss + rho * cp.sum_squares(d))).solve(solver=cp.CLARABEL)

        out[f"certified_{n}_clarabel"] = median_time(clarabel, repeats=1)
    return out


ITERATION_RUNS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("paper", "random", {}),
    ("paper", "pool", {}),
    ("paper", "qs", {}),
    ("prefmpc", "random", {}),
    ("prefmpc", "pool", {}),
    ("prefmpc", "qs", {}),
    ("prefmpc", "pool", {"acquisition": "bald"}),
    ("prefmpc", "pool", {"acquisition": "ud"}),
    ("prefmpc", "pool", {"acquisition": "margin"}),
    ("prefmpc", "qs", {"qs_x0": "farthest"}),
    ("prefmpc", "pool", {"acquisition": "decision"}),
    ("prefmpc", "qs", {"qs_x0": "decision"}),
)


def bench_iteration(runs=ITERATION_RUNS) -> dict[str, float]:
    """Wall time of one AL iteration (label in to next query ready) per recipe and strategy.

    Measured on the core at the paper's sizes with the experiment's batched simulator, from
    the label of iteration k = 1 told to the first request of iteration 2: retraining (the
    paper's two fits, or prefmpc's certified fit and its bootstrap ensemble), the evaluation
    episodes, the stability check and the next selection (with its simulations for QS). D^0 and pool
    trajectories are cached as in a real run; code is compiled by a first pass.
    """
    plant = oscillating_masses()
    oracle = PreferenceFunction(plant.C)
    out: dict[str, float] = {}
    for recipe, strategy, options in runs:
        cfg = ALConfig.flat(iterations=3, recipe=recipe, **options)
        problem = make_problem(cfg, plant, np.random.default_rng(0))
        simulator = BatchSimulator(plant, cfg.sizes.horizon)
        cache: dict = {}
        times = []
        for rep in range(3):
            cache = {k: v for k, v in cache.items() if k[0].startswith("c")}  # C^0 only
            loop = ALLoop(problem, strategy, cfg, np.random.default_rng(rep))
            while len(loop.history) < 2 or not isinstance(loop.next_request(), LabelRequest):
                _answer(loop, simulator, oracle, cache)
            t0 = time.perf_counter()
            _answer(loop, simulator, oracle, cache)  # the label: retrain, evaluate, select
            while not isinstance(loop.next_request(), LabelRequest):
                _answer(loop, simulator, oracle, cache)
            times.append(time.perf_counter() - t0)
        extra = "".join(f" {v}" for v in options.values())
        out[f"iteration_{recipe}_{strategy}{extra}"] = statistics.median(times)
    return out


PEERS = STRATEGIES.names(tagged="peer")


def bench_peer_labels(strategies: tuple[str, ...] = PEERS) -> dict[str, float]:
    """Wall time per label of each peer (label in to next query ready: its learning, its next
    proposal, the episodes of the query and of a new best on the evaluation states), mean and
    max over every label of a run at the paper's budget (|D^0| + 20 = 40 labels), on the core
    with the experiment's batched simulator; a first run compiles (JAX, numba)."""
    plant = oscillating_masses()
    oracle = PreferenceFunction(plant.C)
    cfg = ALConfig()
    problem = make_problem(cfg, plant, np.random.default_rng(0))
    out: dict[str, float] = {}
    for strategy in strategies:
        for rep in range(2):
            loop = make_loop(problem, strategy, cfg, np.random.default_rng(rep))
            simulator = BatchSimulator(plant, cfg.sizes.horizon)
            cache: dict = {}
            times: list[float] = []
            while (request := loop.next_request()) is not None:
                t0 = time.perf_counter()
                _answer(loop, simulator, oracle, cache)
                if isinstance(request, LabelRequest):
                    while not isinstance(loop.next_request(), LabelRequest | None):
                        _answer(loop, simulator, oracle, cache)
                    times.append(time.perf_counter() - t0)
        assert len(times) == cfg.sizes.label_budget
        out[f"label_{strategy}_mean"] = statistics.fmean(times)
        out[f"label_{strategy}_max"] = max(times)
    return out


def _answer(loop, simulator, oracle, cache) -> None:
    """Answer the current request of ``loop`` (as `drive` does, one request only)."""
    request = loop.next_request()
    if isinstance(request, LabelRequest):
        for task in request.tasks:
            loop.tell_label(task.pair_id, oracle(loop.trajectory(task.first),
                                                 loop.trajectory(task.second)))  # fmt: skip
        return
    missing = [t for t in request.tasks if t.key not in cache]
    if missing:
        cache.update(simulator(missing))
    for task in request.tasks:
        loop.tell_trajectory(task.key, cache[task.key])


def bench_seed() -> dict[str, float]:
    """One whole seed of the paper's comparison (random, pool, qs, full), in this process.

    Includes simulating D^0, the pool and every evaluation; compilation is already done by the
    earlier benchmarks of `main` (run alone, add ~2 s of first-call compilation).
    """
    t0 = time.perf_counter()
    run_direct(ALConfig(), oscillating_masses())
    return {"seed_all_strategies": time.perf_counter() - t0}


def main() -> None:
    for fn in (bench_training, bench_iteration, bench_peer_labels, bench_seed):
        for key, value in fn().items():
            print(f"{key:40s} {value:10.4f}")


if __name__ == "__main__":
    main()
