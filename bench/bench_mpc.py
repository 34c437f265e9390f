"""Function-level benchmark of the MPC law: condensed vs sparse OSQP formulation, same run.

Closed loops of the default plant (oscillating masses) from random initial states in X0 under a
few random diagonal thetas; every episode starts with ``MPC.reset()``. Each episode is run by the
condensed and by the sparse MPC back to back, so both see the same machine load.

Also: the same per-solve figures under the learner's C^0 thetas (what the graph's MPC node
solves while the learner builds C^0's trajectories, `bench_graph.py`), and the physical limit of
an ADMM iteration: its flops against this machine's one-thread dense flop rate (numpy matmul).

Targets (condensed, issue #12): median solve <= 30 us, p99 <= 200 us, no solve over 2 ms;
>= 15,000 closed-loop steps/s.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
for _pkg in ("prefmpc_plant", "prefmpc_mpc"):
    _src = str(_ROOT / "src" / _pkg)
    if _src not in sys.path:
        sys.path.insert(0, _src)

from prefmpc_mpc import MPC, Theta  # noqa: E402
from prefmpc_plant import LinearPlant, plant_by_name  # noqa: E402

FORMULATIONS = ("condensed", "sparse")
STEPS = 60  # closed-loop steps per episode (12 s at Ts = 0.2 s)
C0_STEPS = 30  # the learner's episodes


def c0_theta(rng: np.random.Generator, nx: int, nu: int) -> Theta:
    """The learner's C^0 distribution: every diagonal entry of Q, R, P 10^U(-2, 2)."""
    q, r, p = (10.0 ** rng.uniform(-2.0, 2.0, size=n) for n in (nx, nu, nx))
    return Theta.diagonal(q, r, p)


def random_diagonal_theta(rng: np.random.Generator, nx: int, nu: int) -> Theta:
    """Diagonal theta with Q, P ~ 10^U(-1, 2) and R ~ 10^U(-3, 0) element-wise."""
    return Theta.diagonal(
        10.0 ** rng.uniform(-1, 2, nx),
        10.0 ** rng.uniform(-3, 0, nu),
        10.0 ** rng.uniform(-1, 2, nx),
    )


def _episodes(plant: LinearPlant, n_solves: int, n_theta: int, seed: int, x0_scale: float):
    rng = np.random.default_rng(seed)
    thetas = [random_diagonal_theta(rng, plant.nx, plant.nu) for _ in range(n_theta)]
    n_episodes = max(n_theta, -(-n_solves // STEPS))
    x0s = plant.sample_x0(rng, n_episodes) * x0_scale
    return thetas, x0s


def _percentiles(us: np.ndarray) -> dict[str, float]:
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "mean_us": float(us.mean()),
    }


def _summary(wall: np.ndarray) -> dict[str, float]:
    us = 1e6 * wall
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "mean_us": float(us.mean()),
    }


def _solve_pass(
    plant: LinearPlant, thetas: list[Theta], x0s: np.ndarray, kw: dict[str, Any]
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray]:
    """One pass over every episode with fresh MPCs: per formulation, per-solve wall time, OSQP
    time and iterations; and per solve whether the condensed plan touches a bound."""
    mpcs = {f: [MPC(plant, th, formulation=f, **kw) for th in thetas] for f in FORMULATIONS}
    size = len(x0s) * STEPS
    out = {f: (np.empty(size), np.empty(size), np.empty(size, np.int64)) for f in FORMULATIONS}
    saturated = np.zeros(size, dtype=bool)
    clock = time.perf_counter
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for e, x0 in enumerate(x0s):
            for f in FORMULATIONS:
                mpc = mpcs[f][e % len(thetas)]
                mpc.reset()
                x = x0.copy()
                wall, osqp_t, iters = out[f]
                for k in range(e * STEPS, (e + 1) * STEPS):
                    t0 = clock()
                    sol = mpc.solve(x)
                    wall[k] = clock() - t0
                    osqp_t[k] = sol.solve_time
                    iters[k] = sol.iterations
                    if f == "condensed":
                        saturated[k] = np.any(np.abs(sol.u_seq) >= plant.u_max - 1e-6)
                    x = plant.step(x, sol.u)
    finally:
        if gc_was_enabled:
            gc.enable()
    return out, saturated


def bench_solve(
    n: int = 6000,
    *,
    n_theta: int = 4,
    seed: int = 0,
    x0_scale: float = 1.0,
    repeats: int = 3,
    plant: LinearPlant | None = None,
    mpc_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Per-solve wall time (perf_counter around ``MPC.solve``) and OSQP's own solve_time.

    About ``n`` solves per formulation: episodes of STEPS ticks from random x0 in
    ``x0_scale`` * X0, thetas cycled over episodes; ``mpc_kwargs`` go to both MPCs. Garbage
    collection is off while timing.

    The whole sequence runs ``repeats`` times, each with fresh MPCs. Solves are deterministic
    (checked: the iteration counts of every pass are equal), so solve k does the same work in
    every pass, and the minimum over passes is its cost without the stalls of this shared VM
    (a stall of tens of ms hits a few random solves of one pass, never the same solve in all).
    Figures are of that per-solve minimum; ``max_single_us`` is the largest single wall time.
    Returns figures in microseconds per formulation plus ``ratio_median`` (sparse / condensed).
    """
    plant = plant or plant_by_name()
    thetas, x0s = _episodes(plant, n, n_theta, seed, x0_scale)
    passes, saturated = zip(
        *(_solve_pass(plant, thetas, x0s, mpc_kwargs or {}) for _ in range(repeats)), strict=True
    )
    out: dict[str, Any] = {"solves_per_formulation": len(x0s) * STEPS, "repeats": repeats}
    for f in FORMULATIONS:
        wall = np.stack([p[f][0] for p in passes])
        osqp_t = np.stack([p[f][1] for p in passes]).min(axis=0)
        iters = passes[0][f][2]
        if any(not np.array_equal(p[f][2], iters) for p in passes[1:]):
            raise RuntimeError(f"{f}: iteration counts differ between passes; not deterministic")
        out[f] = {
            **_summary(wall.min(axis=0)),
            "around_osqp_median_us": float(1e6 * np.median(wall.min(axis=0) - osqp_t)),
            "max_single_us": float(1e6 * wall.max()),
            "osqp_median_us": float(1e6 * np.median(osqp_t)),
            "osqp_p99_us": float(1e6 * np.percentile(osqp_t, 99)),
            "osqp_max_us": float(1e6 * np.max(osqp_t)),
            "iterations_median": float(np.median(iters)),
            "iterations_mean": float(np.mean(iters)),
            "iterations_max": int(np.max(iters)),
        }
    out["ratio_median"] = out["sparse"]["median_us"] / out["condensed"]["median_us"]
    out["condensed_plan_saturated_fraction"] = float(saturated[0].mean())
    out["x0_scale"] = x0_scale
    return out


def bench_c0(n_episodes: int = 100, *, seed: int = 2, repeats: int = 3) -> dict[str, Any]:
    """Per-solve wall time of the condensed MPC on the graph's workload: C^0 thetas (10 of them,
    one per episode in turn, ``set_theta`` between episodes, not timed), episodes of C0_STEPS
    ticks from x0 in X0; the minimum over ``repeats`` identical passes per solve."""
    plant = plant_by_name()
    rng = np.random.default_rng(seed)
    thetas = [c0_theta(rng, plant.nx, plant.nu) for _ in range(10)]
    x0s = plant.sample_x0(rng, n_episodes)
    size = n_episodes * C0_STEPS
    walls: list[np.ndarray] = []
    iters: np.ndarray | None = None
    clock = time.perf_counter
    for _ in range(repeats):
        mpc = MPC(plant, thetas[0])
        wall, its = np.empty(size), np.empty(size, np.int64)
        gc.disable()
        try:
            for e, x0 in enumerate(x0s):
                mpc.set_theta(thetas[e % len(thetas)])
                x = x0
                for k in range(e * C0_STEPS, (e + 1) * C0_STEPS):
                    t0 = clock()
                    sol = mpc.solve(x)
                    wall[k] = clock() - t0
                    its[k] = sol.iterations
                    x = plant.step(x, sol.u)
        finally:
            gc.enable()
        if iters is not None and not np.array_equal(its, iters):
            raise RuntimeError("C^0: iteration counts differ between passes; not deterministic")
        walls.append(wall)
        iters = its
    us = 1e6 * np.min(walls, axis=0)
    assert iters is not None  # repeats >= 1
    return {
        **_percentiles(us),
        "solves": size,
        "repeats": repeats,
        "iterations_mean": float(iters.mean()),
        "iterations_median": float(np.median(iters)),
    }


def machine_gflops(size: int = 1000) -> float:
    """One thread's dense flop rate: the best of five size x size matmuls (numpy's BLAS)."""
    from threadpoolctl import threadpool_limits

    a, b = np.ones((size, size)), np.ones((size, size))
    with threadpool_limits(1):
        a @ b
        best = min(_timed(lambda: a @ b) for _ in range(5))
    return 2.0 * size**3 / best / 1e9


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def admm_flops(mpc: MPC) -> dict[str, float]:
    """Flops of one OSQP ADMM iteration and of one termination check for the condensed QP.

    KKT [P + sigma I, A'; A, -I/rho] with A = [I; G_x]: eliminating the diagonal block first,
    the factor has the dense lower triangle of the n x n block plus nnz(A) entries; a solve is a
    forward and a backward substitution (2 flops per entry each). An iteration adds about ten
    vector operations over n + m; a check needs P x (upper triangle, each entry used twice),
    A x, A'y and the norms."""
    n, m = mpc.n_variables, mpc.n_constraints
    nnz_a = mpc.qp.A_csc.nnz
    nnz_l = n * (n - 1) // 2 + nnz_a
    nnz_p = n * (n + 1) // 2
    iteration = 4 * nnz_l + 2 * (n + m) + 20 * (n + m)
    check = 4 * nnz_p + 4 * nnz_a + 10 * (n + m)
    return {"iteration_flops": float(iteration), "check_flops": float(check)}


def bench_admm_limit(repeats: int = 2000) -> dict[str, Any]:
    """Measured OSQP time per ADMM iteration and per termination check (solves from zeros that
    cannot meet eps = 1e-15 in 24 iterations, with and without checks; the difference of 24
    and 4 iterations divided by 20) against the flops of each at this machine's dense flop
    rate; and a warm tick's one-iteration solve (the usual tick: one iteration, one check)."""
    plant = plant_by_name()
    mpc = MPC(plant, random_diagonal_theta(np.random.default_rng(0), plant.nx, plant.nu))
    x = 10.0 * plant.x0_max  # saturating: from zeros ADMM needs many iterations
    for _ in range(3):
        sol = mpc.solve(x)
        x = plant.step(x, sol.u)
    core = mpc.solver._solver
    settings = mpc.solver.settings
    zeros = (np.zeros(mpc.n_variables), np.zeros(mpc.n_constraints))
    ws = (mpc._ws_x.copy(), mpc._ws_y.copy())

    # (max_iter, check_termination, start, eps): rho adapts only at iteration 25, never here
    configs = {
        "it24": (24, 0, zeros, 1e-15),
        "it4": (4, 0, zeros, 1e-15),
        "chk24": (24, 1, zeros, 1e-15),
        "chk4": (4, 1, zeros, 1e-15),
        "one": (1, 1, ws, 1e-7),
    }
    best = dict.fromkeys(configs, math.inf)
    batch = max(repeats // 10, 1)
    for _ in range(10):  # interleaved, so that every configuration sees the same load
        for name, (max_iter, check, start, eps) in configs.items():
            settings.max_iter, settings.check_termination = max_iter, check
            settings.eps_abs = settings.eps_rel = eps
            core.update_settings(settings)
            t0 = time.perf_counter()
            for _ in range(batch):
                core.warm_start(*start)
                core.solve()
            best[name] = min(best[name], (time.perf_counter() - t0) / batch)
            if max_iter > 1 and core.info.iter != max_iter:
                raise RuntimeError(f"OSQP stopped at {core.info.iter} < {max_iter} iterations")
    iteration = (best["it24"] - best["it4"]) / 20
    with_check = (best["chk24"] - best["chk4"]) / 20
    one = best["one"]
    flops = admm_flops(mpc)
    gflops = machine_gflops()
    return {
        "iteration_us": 1e6 * iteration,
        "check_us": 1e6 * (with_check - iteration),
        "one_iteration_solve_us": 1e6 * one,
        **flops,
        "machine_gflops": gflops,
        "iteration_limit_us": flops["iteration_flops"] / gflops / 1e3,
        "check_limit_us": flops["check_flops"] / gflops / 1e3,
    }


def bench_closed_loop(
    n_episodes: int = 100, *, n_theta: int = 4, seed: int = 1, plant: LinearPlant | None = None
) -> dict[str, Any]:
    """Closed-loop steps per second (``u = mpc(x); x = plant.step(x, u)``, reset per episode)."""
    plant = plant or plant_by_name()
    thetas, x0s = _episodes(plant, n_episodes * STEPS, n_theta, seed, 1.0)
    out: dict[str, Any] = {"steps": len(x0s) * STEPS}
    for f in FORMULATIONS:
        mpcs = [MPC(plant, th, formulation=f) for th in thetas]
        gc.disable()
        try:
            t0 = time.perf_counter()
            for e, x0 in enumerate(x0s):
                mpc = mpcs[e % len(mpcs)]
                mpc.reset()
                x = x0
                for _ in range(STEPS):
                    x = plant.step(x, mpc(x))
            elapsed = time.perf_counter() - t0
        finally:
            gc.enable()
        out[f] = {
            "steps_per_s": out["steps"] / elapsed,
            "us_per_step": 1e6 * elapsed / out["steps"],
        }
    out["ratio_steps_per_s"] = out["condensed"]["steps_per_s"] / out["sparse"]["steps_per_s"]
    return out


def _print_solve(title: str, r: dict[str, Any]) -> None:
    print(
        f"{title}  ({r['solves_per_formulation']} solves each, min of {r['repeats']} passes per"
        f" solve, x0 in {r['x0_scale']:g} * X0, "
        f"condensed plan saturated in {100 * r['condensed_plan_saturated_fraction']:.1f}% ticks)"
    )
    for f in FORMULATIONS:
        s = r[f]
        print(
            f"  {f:9s} median {s['median_us']:7.1f} us  p99 {s['p99_us']:7.1f}"
            f"  max {s['max_us']:8.1f} (single pass {s['max_single_us']:.0f})"
            f"  mean {s['mean_us']:6.1f} | around OSQP {s['around_osqp_median_us']:5.1f}"
            f" | OSQP median {s['osqp_median_us']:6.1f} p99"
            f" {s['osqp_p99_us']:7.1f} max {s['osqp_max_us']:7.1f}"
            f" | iters median {s['iterations_median']:.0f}"
            f" mean {s['iterations_mean']:.1f} max {s['iterations_max']}"
        )
    print(f"  sparse / condensed median: {r['ratio_median']:.2f}x")


def main() -> None:
    _print_solve("bench_solve", bench_solve())
    _print_solve("bench_solve (saturating: x0 in 10 * X0)", bench_solve(3000, x0_scale=10.0))
    c0 = bench_c0()
    print(
        f"bench_c0 (the graph's workload: C^0 thetas, {c0['solves']} solves, min of"
        f" {c0['repeats']} passes) median {c0['median_us']:.1f} us  p99 {c0['p99_us']:.1f}"
        f"  max {c0['max_us']:.1f}  mean {c0['mean_us']:.1f} | iters median"
        f" {c0['iterations_median']:.0f} mean {c0['iterations_mean']:.1f}"
    )
    a = bench_admm_limit()
    print(
        f"ADMM iteration {a['iteration_us']:.2f} us ({a['iteration_flops'] / 1e3:.1f} kflop,"
        f" {a['iteration_limit_us']:.2f} us at {a['machine_gflops']:.0f} GFlop/s), termination"
        f" check {a['check_us']:.2f} us ({a['check_flops'] / 1e3:.1f} kflop,"
        f" {a['check_limit_us']:.2f} us); a 1-iteration solve {a['one_iteration_solve_us']:.1f} us"
    )
    r = bench_closed_loop()
    print(f"bench_closed_loop ({r['steps']} steps)")
    for f in FORMULATIONS:
        print(f"  {f:9s} {r[f]['steps_per_s']:9.0f} steps/s  ({r[f]['us_per_step']:.1f} us/step)")
    print(f"  condensed / sparse: {r['ratio_steps_per_s']:.2f}x")


if __name__ == "__main__":
    main()
