"""Benchmark of every built-in plant beside the paper's masses, in the same run.

Per plant, with its own learning defaults (horizon, episode steps, C^0 weights) and C^0 thetas:

* the MPC tick (`MPC.solve`: OSQP + the exact active-set step on the plant's linear model),
  median and p99 over the ticks of per-step closed loops;
* closed-loop steps per second of the per-step path (``u = mpc(x); x = plant.step(x, u)``, the
  graph's), with the plant's step alone beside it;
* closed-loop steps per second of the batched path (`prefmpc_mpc.batch.BatchMPC`, B states of
  one theta: a MuJoCo plant steps them by `mujoco.rollout`), one rollout thread and two.

Each figure's baseline is the masses' same figure of the same run: ratio < 1 means the plant
costs more. MuJoCo plants pay for their physics: the step, not the MPC, is what differs.
"""

from __future__ import annotations

import gc
import time
from typing import Any

import numpy as np
from timing import Figure

from prefmpc_mpc import MPC, Theta
from prefmpc_mpc.batch import BatchMPC
from prefmpc_plant.registry import PLANTS as REGISTRY
from prefmpc_plant.registry import plant_by_name

PLANTS = ("oscillating_masses", "double_integrator", "cartpole", "planar_quadrotor")
BASELINE = "oscillating_masses"


def c0_thetas(plant: Any, n: int, rng: np.random.Generator) -> list[Theta]:
    """The learner's C^0 draws for this plant: diagonals 10^U(its c0_log10_range)."""
    lo, hi = plant.defaults.get("c0_log10_range", (-2.0, 2.0))
    sizes = (plant.nx, plant.nu, plant.nx)
    return [Theta.diagonal(*(10.0 ** rng.uniform(lo, hi, size=k) for k in sizes)) for _ in range(n)]


def bench_plant(name: str, *, episodes: int, batch: int, seed: int = 0) -> dict[str, Any]:
    plant = plant_by_name(name)
    horizon = int(plant.defaults.get("horizon", 30))
    steps = int(plant.defaults.get("n_steps", 30))
    rng = np.random.default_rng(seed)
    thetas = c0_thetas(plant, 4, rng)
    x0s = plant.sample_x0(rng, episodes)
    mpcs = [MPC(plant, th, horizon) for th in thetas]
    solve, step = [], []
    gc.disable()
    try:
        t_all = time.perf_counter()
        for e, x0 in enumerate(x0s):
            mpc = mpcs[e % len(mpcs)]
            mpc.reset()
            x = x0
            for _ in range(steps):
                t0 = time.perf_counter()
                u = mpc(x)
                t1 = time.perf_counter()
                x = plant.step(x, u)
                step.append(time.perf_counter() - t1)
                solve.append(t1 - t0)
        loop_s = time.perf_counter() - t_all
    finally:
        gc.enable()
    out: dict[str, Any] = {
        "nx": plant.nx, "nu": plant.nu, "horizon": horizon, "steps": steps,
        "tick_median_us": 1e6 * float(np.median(solve)),
        "tick_p99_us": 1e6 * float(np.percentile(solve, 99)),
        "step_median_us": 1e6 * float(np.median(step)),
        "loop_steps_per_s": len(solve) / loop_s,
    }  # fmt: skip
    X0 = plant.sample_x0(rng, batch)
    for threads in (1, 2):
        runner = plant
        if threads > 1:
            if not hasattr(plant, "threads"):
                continue
            runner = REGISTRY.load(name)(threads=threads)  # a MuJoCo factory: a rollout pool
        rates = []
        for theta in thetas[:2]:
            bm = BatchMPC(runner, theta, horizon)
            bm.rollout(X0[:8], steps)  # the cache of active sets warm, as in an experiment
            t0 = time.perf_counter()
            bm.rollout(X0, steps)
            rates.append(batch * steps / (time.perf_counter() - t0))
        out[f"batch_steps_per_s_{threads}"] = float(np.median(rates))
    return out


def bench_plants(quick: bool = False) -> dict[str, Any]:
    episodes, batch = (8, 100) if quick else (25, 200)
    return {name: bench_plant(name, episodes=episodes, batch=batch) for name in PLANTS}


def figures(r: dict[str, Any]) -> list[Figure]:
    base = r[BASELINE]
    out = []
    for name, p in r.items():
        if name == BASELINE:
            continue
        size = f"nx={p['nx']} nu={p['nu']}, N={p['horizon']}"
        out += [
            Figure(f"{name}: MPC tick median", p["tick_median_us"], "us",
                   base["tick_median_us"], "the masses' (nx=6 nu=2, N=30)",
                   note=f"{size}; p99 {p['tick_p99_us']:.0f} us (masses "
                   f"{base['tick_p99_us']:.0f})"),
            Figure(f"{name}: closed-loop steps/s, per step", p["loop_steps_per_s"], "/s",
                   base["loop_steps_per_s"], "the masses'", higher_is_better=True,
                   note=f"its step alone {p['step_median_us']:.1f} us (masses "
                   f"{base['step_median_us']:.1f} us)"),
            Figure(f"{name}: closed-loop steps/s, batched", p["batch_steps_per_s_1"], "/s",
                   base["batch_steps_per_s_1"], "the masses'", higher_is_better=True,
                   note="one thread" + (
                       f"; rollout on 2 threads {p['batch_steps_per_s_2']:,.0f}/s"
                       if "batch_steps_per_s_2" in p else "")),
        ]  # fmt: skip
    return out


def main() -> None:
    from timing import table

    print(table(figures(bench_plants())))


if __name__ == "__main__":
    main()
