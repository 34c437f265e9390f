"""Benchmark of the batched exact closed loop (`prefmpc_mpc.batch`) beside the per-step path.

Closed-loop steps/s of ``BatchMPC(plant, theta).rollout(x0s, 30)`` for B = 200 and 2000 initial
states from X0, timed cold (a new BatchMPC per rollout, so the cache of active sets is built
inside the timing, as ``simulate_batch`` does) and warm (a second rollout of new states on the
same object), beside the per-step baseline ``simulate(plant, MPC(plant, theta), x0)`` measured
in the same run on a subset of the states. Three thetas: a C^0 draw, a learned-like one (full
Q, R = 1e-9 I, P = 0: cond(H) ~ 1e10, as thetas learned with R -> 0 are), and a hard one (rank-2
Q, R = 1e-9 I: bang-bang plans whose active sets rarely repeat across states, so nearly every
state costs new reduced solves).

The physical limit: a member's tick is, at best, one product of its affine law (nx+1, n+nu) with
(x, 1) plus the plant step; the flops of a batched tick against this machine's numpy matmul
flops (the same product as one (B, nx+1) x (nx+1, n+nu) gemm, and a large square gemm), and the
bytes of the gathered laws against its copy bandwidth (the gather is what the tick waits on).

Target: >= 100,000 closed-loop steps/s.
"""

from __future__ import annotations

import gc
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
for _pkg in ("prefmpc_plant", "prefmpc_mpc", "prefmpc_learner"):
    _src = str(_ROOT / "src" / _pkg)
    if _src not in sys.path:
        sys.path.insert(0, _src)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import Figure  # noqa: E402

from prefmpc_learner.loop.problem import random_diagonal_theta  # noqa: E402
from prefmpc_learner.trajectory import simulate  # noqa: E402
from prefmpc_mpc import MPC, Theta  # noqa: E402
from prefmpc_mpc.batch import BatchMPC  # noqa: E402
from prefmpc_plant import LinearPlant, plant_by_name  # noqa: E402

STEPS = 30
HORIZON = 30
TARGET = 100_000.0


def bench_thetas(plant: LinearPlant) -> dict[str, Theta]:
    """The three thetas (fixed seeds; the hard one's seed is the hardest of seeds 0-9 but one,
    by active sets solved per state)."""
    nx, nu = plant.nx, plant.nu
    L = np.random.default_rng(1).normal(size=(nx, nx))
    rng = np.random.default_rng(4)
    Lh, V = rng.normal(size=(nx, nx)), rng.normal(size=(nx, 2))
    tiny = 1e-9 * np.eye(nu)
    return {
        "C^0": random_diagonal_theta(nx, nu, np.random.default_rng(0)),
        "learned-like": Theta(Q=L @ L.T, R=tiny, P=np.zeros((nx, nx))),
        "hard": Theta(Q=V @ V.T, R=tiny, P=Lh @ Lh.T),
    }


def _timed(fn: Any) -> tuple[Any, float]:
    gc.collect()
    gc.disable()
    try:
        t0 = time.perf_counter()
        out = fn()
        return out, time.perf_counter() - t0
    finally:
        gc.enable()


def _per_step(plant: LinearPlant, theta: Theta, x0s: np.ndarray) -> float:
    """Steps/s of MPC + simulate over x0s (one MPC, reset per trajectory by simulate)."""
    mpc = MPC(plant, theta, HORIZON)
    _, t = _timed(lambda: [simulate(plant, mpc, x0, STEPS) for x0 in x0s])
    return len(x0s) * STEPS / t


def _batched(plant: LinearPlant, theta: Theta, x0s: np.ndarray, warm_x0s: np.ndarray) -> dict:
    def cold() -> tuple[BatchMPC, Any]:
        bm = BatchMPC(plant, theta, HORIZON)
        return bm, bm.rollout(x0s, STEPS)

    (bm, r), t = _timed(cold)
    r2, t2 = _timed(lambda: bm.rollout(warm_x0s, STEPS))
    steps = len(x0s) * STEPS
    return {
        "B": len(x0s),
        "steps_per_s": steps / t,
        "warm_steps_per_s": len(warm_x0s) * STEPS / t2,
        "fallback": r.n_fallback,
        "warm_fallback": r2.n_fallback,
        "regions": r.new_regions,
        "warm_new_regions": r2.new_regions,
        "rescued_ticks": r.rescued,
        "iterations_mean": r.active_set_iterations["mean"],
        "first_guess": r.active_set_iterations["first_guess"],
    }


def machine_limits(B: int, plant: LinearPlant) -> dict[str, float]:
    """Flops and bytes of one batched tick of B members, and what this machine does."""
    nx, nu = plant.nx, plant.nu
    n = HORIZON * nu
    law = (nx + 1) * (n + nu)
    flops = 2.0 * B * (law + (nx + nu) * nx)  # law product + plant step
    rng = np.random.default_rng(0)
    X1 = rng.normal(size=(B, nx + 1))
    M = rng.normal(size=(nx + 1, n + nu))
    out = np.empty((B, n + nu))
    reps = max(20, 200_000 // B)
    _, t = _timed(lambda: [np.matmul(X1, M, out=out) for _ in range(reps)])
    small_gflops = 2.0 * B * law * reps / t / 1e9
    big = rng.normal(size=(1000, 1000))
    np.matmul(big, big)
    _, t = _timed(lambda: [np.matmul(big, big) for _ in range(3)])
    big_gflops = 3 * 2e9 / t / 1e9
    src = rng.normal(size=(B, law))
    dst = np.empty_like(src)

    def copy() -> None:
        for _ in range(reps):
            np.copyto(dst, src)

    _, t = _timed(copy)
    bandwidth = 2.0 * src.nbytes * reps / t  # read + write
    gather_bytes = 8.0 * B * law
    return {
        "B": B,
        "flops_per_tick": flops,
        "gemm_gflops_same_shape": small_gflops,
        "gemm_gflops_1000": big_gflops,
        "limit_steps_per_s_flops": B / (flops / (big_gflops * 1e9)),
        "limit_steps_per_s_same_shape": B / (flops / (small_gflops * 1e9)),
        "gather_bytes_per_tick": gather_bytes,
        "copy_bandwidth_gb_s": bandwidth / 1e9,
        "limit_steps_per_s_memory": B / (2.0 * gather_bytes / bandwidth),
    }


def bench_batch(
    sizes: tuple[int, ...] = (200, 2000), n_baseline: int = 100, *, quick: bool = False
) -> dict[str, Any]:
    """Every figure of this benchmark as a dict (see the module docstring)."""
    plant = plant_by_name()
    if quick:
        n_baseline = min(n_baseline, 40)
    out: dict[str, Any] = {"steps": STEPS, "horizon": HORIZON, "thetas": {}}
    for name, theta in bench_thetas(plant).items():
        rng = np.random.default_rng(7)
        doc: dict[str, Any] = {"cond_H": float(np.linalg.cond(BatchMPC(plant, theta)._Pd))}
        doc["per_step_steps_per_s"] = _per_step(plant, theta, plant.sample_x0(rng, n_baseline))
        for B in sizes:
            x0s, warm = plant.sample_x0(rng, B), plant.sample_x0(rng, B)
            r = _batched(plant, theta, x0s, warm)
            r["ratio"] = r["steps_per_s"] / doc["per_step_steps_per_s"]
            doc[f"B{B}"] = r
        out["thetas"][name] = doc
    out["limits"] = machine_limits(max(sizes), plant)
    return out


def figures(r: dict[str, Any]) -> list[Figure]:
    """Rows for bench/run.py: steps/s per theta and B beside the per-step path."""
    rows = []
    lim = r["limits"]
    for name, doc in r["thetas"].items():
        for key, b in doc.items():
            if not key.startswith("B"):
                continue
            rows.append(
                Figure(
                    f"batched steps/s, {name}, B={b['B']}",
                    b["steps_per_s"],
                    "/s",
                    doc["per_step_steps_per_s"],
                    "MPC + simulate",
                    higher_is_better=True,
                    target=(">=", TARGET) if name != "hard" else None,
                    note=f"cold (cache built inside); warm {b['warm_steps_per_s']:,.0f}/s; "
                    f"fallback {b['fallback']}/{b['B']}; {b['regions']} active sets solved; "
                    f"{b['iterations_mean']:.2f} law evaluations per tick; cond(H) "
                    f"{doc['cond_H']:.1e}",
                )
            )
    B = lim["B"]
    c0 = r["thetas"]["C^0"][f"B{B}"]["steps_per_s"]
    rows.append(
        Figure(
            f"batched steps/s, C^0, B={B}, vs the flops limit",
            c0,
            "/s",
            lim["limit_steps_per_s_flops"],
            "flops limit",
            higher_is_better=True,
            note=f"a tick of {B} members is {lim['flops_per_tick'] / 1e6:.2f} Mflop (law product "
            f"+ plant step); numpy gemm {lim['gemm_gflops_1000']:.1f} GFlop/s at 1000^2 (the "
            f"baseline), {lim['gemm_gflops_same_shape']:.1f} GFlop/s at the tick's own shape "
            f"({lim['limit_steps_per_s_same_shape']:,.0f} steps/s); the gather of the members' "
            f"laws, {lim['gather_bytes_per_tick'] / 1e6:.1f} MB per tick at "
            f"{lim['copy_bandwidth_gb_s']:.1f} GB/s copy bandwidth, allows "
            f"{lim['limit_steps_per_s_memory']:,.0f} steps/s",
        )
    )
    return rows


def main() -> None:
    import argparse

    from timing import table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer baseline trajectories")
    args = ap.parse_args()
    r = bench_batch(quick=args.quick)
    print(table(figures(r)))
    lim = r["limits"]
    for name, doc in r["thetas"].items():
        for key, b in doc.items():
            if key.startswith("B"):
                print(
                    f"{name:13s} B={b['B']:5d}: {b['steps_per_s']:>11,.0f} steps/s cold, "
                    f"{b['warm_steps_per_s']:>11,.0f} warm, {b['ratio']:6.1f}x the per-step "
                    f"path ({doc['per_step_steps_per_s']:,.0f}/s), fallback {b['fallback']}, "
                    f"{b['regions']} sets solved"
                )
    c0 = r["thetas"]["C^0"][f"B{lim['B']}"]["steps_per_s"]
    print(
        f"limit at B={lim['B']}: {lim['limit_steps_per_s_flops']:,.0f} steps/s by flops "
        f"({lim['gemm_gflops_1000']:.1f} GFlop/s), {lim['limit_steps_per_s_memory']:,.0f} by the "
        f"law gather's memory traffic; C^0 at B={lim['B']} ({c0:,.0f}/s) is "
        f"{lim['limit_steps_per_s_flops'] / c0:.0f}x below the flops limit and "
        f"{lim['limit_steps_per_s_memory'] / c0:.1f}x below the memory one"
    )


if __name__ == "__main__":
    main()
