"""Function-level benchmark of the MPC law: condensed vs sparse OSQP formulation, same run.

Closed loops of the default plant (oscillating masses) from random initial states in X0 under a
few random diagonal thetas; every episode starts with ``MPC.reset()``. Each episode is run by the
condensed and by the sparse MPC back to back, so both see the same machine load.

Targets (condensed): median solve <= 60 us, no solve over 2 ms, >= 15,000 closed-loop steps/s.
"""

from __future__ import annotations

import gc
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
            f"  mean {s['mean_us']:6.1f} | OSQP median {s['osqp_median_us']:6.1f} p99"
            f" {s['osqp_p99_us']:7.1f} max {s['osqp_max_us']:7.1f}"
            f" | iters median {s['iterations_median']:.0f}"
            f" mean {s['iterations_mean']:.1f} max {s['iterations_max']}"
        )
    print(f"  sparse / condensed median: {r['ratio_median']:.2f}x")


def main() -> None:
    _print_solve("bench_solve", bench_solve())
    _print_solve("bench_solve (saturating: x0 in 10 * X0)", bench_solve(3000, x0_scale=10.0))
    r = bench_closed_loop()
    print(f"bench_closed_loop ({r['steps']} steps)")
    for f in FORMULATIONS:
        print(f"  {f:9s} {r[f]['steps_per_s']:9.0f} steps/s  ({r[f]['us_per_step']:.1f} us/step)")
    print(f"  condensed / sparse: {r['ratio_steps_per_s']:.2f}x")


if __name__ == "__main__":
    main()
