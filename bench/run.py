"""All benchmarks in one command (``make bench``): each figure beside a plain baseline measured in
the same run, the ratio (speed-up over the baseline), the target and whether it is met.

Sections (``--only`` takes a comma-separated subset, in this order):

* ``mpc``: MPC solve wall time, condensed (OSQP + exact active-set step) vs the sparse OSQP
  formulation, from `bench_mpc.bench_solve`.
* ``loop``: closed-loop steps/s, condensed vs sparse (`bench_mpc.bench_closed_loop`).
* ``batch``: closed-loop steps/s of the batched exact simulator (`prefmpc_mpc.batch`, B = 200
  and 2000 states, three thetas) vs MPC + simulate, and the machine's limit
  (`bench_batch.bench_batch`).
* ``train``: one training at 40 and 300 labels, jitted vs the numpy baseline
  (`bench_learner.bench_training`).
* ``iteration``: one AL iteration (label in to next query ready) per recipe and strategy
  (`bench_learner.bench_iteration`), and the peers' time per label, mean over a 40-label run
  (`bench_learner.bench_peer_labels`), beside prefmpc's random sampling of the same run.
* ``human``: a labelling session as a person lives it: a default ``prefmpc run --labeler
  human`` (40 answers) answered by clicks in headless Chromium, click -> next query drawn,
  p50 and p95, beside the learner's part of it (answer stored -> next query received, the AL
  iteration time of the graph) in the same run (`bench_human.bench_page`).
* ``seed``: one whole seed (both recipes, every AL strategy, best C^0, test evaluation) as a
  sweep on 2 local Dask workers (`run_experiment`, in a fresh process) vs its loops one after
  the other (`prefmpc_learner.experiment.seed.run_seed` in a fresh process set up as an
  experiment worker); `run_seed` with JAX's compilation cache warm vs empty (the seed with its
  compilation), in a new temporary cache directory; and `run_direct(ALConfig.flat(seed=s))`
  with the batched simulator vs the per-step MPC (the baseline; skipped with ``--quick``).
* ``seeds``: the default experiment on 10 and on 20 seeds as sweeps on 2 local Dask workers
  (`run_experiment`, each in a fresh process of its own; 2 and 4 seeds with ``--quick``) vs the
  same seeds sequentially, estimated as the sum of the loops' wall times the workers measured;
  the peak memory of each worker of the larger one; the scheduler's overhead: the idle fraction
  of the workers, and the smaller sweep on a running cluster (`dask scheduler` and 2 `dask
  worker` processes, ``--scheduler ADDRESS``) vs the same on ``--jobs 2``.
* ``plants``: per built-in plant (the cart-pole, the quadrotor, ...) the MPC tick and the
  closed-loop steps/s, per step and batched, each beside the masses' of the same run
  (`bench_plants.bench_plants`).
* ``graph``: closed-loop lockstep ticks/s through the ROS 2 graph, in one process (default and
  events executor) and one process per node, beside a bare rclpy ping-pong and the direct
  simulation (`bench_graph.run`, each figure in a fresh process, in a private ROS domain).

``--json PATH`` writes every figure, the raw benchmark dicts and the BLAS info.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from functools import partial
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_mpc
from timing import Figure, blas_info, table, timed

SECTIONS = (
    "mpc",
    "loop",
    "batch",
    "plants",
    "train",
    "iteration",
    "human",
    "seed",
    "seeds",
    "graph",
)


def section_mpc(raw: dict[str, Any], quick: bool) -> list[Figure]:
    r = bench_mpc.bench_solve(3000 if quick else 6000)
    raw["mpc_solve"] = r
    c0 = bench_mpc.bench_c0(50 if quick else 100)
    raw["mpc_c0"] = c0
    a = bench_mpc.bench_admm_limit()
    raw["admm_limit"] = a
    c, s = r["condensed"], r["sparse"]
    base = "sparse OSQP"
    peak = f"its flops at {a['machine_gflops']:.0f} GFlop/s (1-thread matmul)"
    return [
        Figure(
            "MPC solve median",
            c["median_us"],
            "us",
            s["median_us"],
            base,
            target=("<=", 30),
            note=f"OSQP with the active-set step {c['osqp_median_us']:.1f} us (solve_time), the "
            f"rest of MPC.solve {c['around_osqp_median_us']:.1f} us (medians per solve)",
        ),
        Figure("MPC solve p99", c["p99_us"], "us", s["p99_us"], base, target=("<=", 200)),
        Figure(
            "MPC solve max",
            c["max_us"],
            "us",
            s["max_us"],
            base,
            target=("<=", 2000),
            note=f"per solve, min over {r['repeats']} identical passes (single-pass max "
            f"{c['max_single_us']:.0f} us: stalls of this shared VM); OSQP's own time max "
            f"{c['osqp_max_us']:.0f} us",
        ),
        Figure(
            "MPC ADMM iterations mean",
            c["iterations_mean"],
            "it",
            s["iterations_mean"],
            base,
            note="condensed: OSQP every tick, its iterate polished by the exact active-set step",
        ),
        Figure(
            "MPC solve median, C^0 thetas",
            c0["median_us"],
            "us",
            note=f"the graph's workload (bench_graph): mean {c0['mean_us']:.1f} us, p99 "
            f"{c0['p99_us']:.0f} us, {c0['iterations_mean']:.1f} ADMM iterations per tick",
        ),
        Figure(
            "OSQP: one ADMM iteration",
            a["iteration_us"],
            "us",
            a["iteration_limit_us"],
            peak,
            note=f"{a['iteration_flops'] / 1e3:.1f} kflop (KKT solve with the dense factor, "
            "vector updates); ratio = the fraction of the flop limit reached",
        ),
        Figure(
            "OSQP: one termination check",
            a["check_us"],
            "us",
            a["check_limit_us"],
            peak,
            note=f"{a['check_flops'] / 1e3:.1f} kflop (P x, A x, A'y, norms)",
        ),
        Figure(
            "OSQP: a warm tick's 1-iteration solve",
            a["one_iteration_solve_us"],
            "us",
            a["iteration_limit_us"] + 2 * a["check_limit_us"],
            peak,
            note="an iteration, its check and the objective at the end; the rest is OSQP's "
            "fixed cost per call (scaling, residuals, solution copy, signal handler)",
        ),
    ]


def section_loop(raw: dict[str, Any], quick: bool) -> list[Figure]:
    r = bench_mpc.bench_closed_loop(50 if quick else 100)
    raw["closed_loop"] = r
    return [
        Figure(
            "closed-loop steps/s",
            r["condensed"]["steps_per_s"],
            "/s",
            r["sparse"]["steps_per_s"],
            "sparse OSQP",
            higher_is_better=True,
            target=(">=", 15000),
        )
    ]


def section_batch(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import bench_batch

    r = bench_batch.bench_batch(quick=quick)
    raw["batch"] = r
    return bench_batch.figures(r)


def section_plants(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import bench_plants

    r = bench_plants.bench_plants(quick=quick)
    raw["plants"] = r
    return bench_plants.figures(r)


def section_train(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import bench_learner

    r = bench_learner.bench_training()
    c = bench_learner.bench_certified_fit()
    raw["training"] = {**r, **c}
    certified = [
        Figure(
            f"prefmpc fits of one iteration (the fit + 16 bootstrap), {n} labels",
            c[f"certified_{n}_numpy"],
            "s",
            c[f"certified_{n}_clarabel"],
            "the same 17 by CVXPY + Clarabel",
            note=f"worst relative gap {c[f'certified_{n}_worst_rel_gap']:.1e}, "
            f"at most {c[f'certified_{n}_max_steps']:.0f} Newton steps",
        )
        for n in (40, 300)
    ]
    return certified + [
        Figure(
            f"training, {n} labels",
            r[f"train_{n}_jit"],
            "s",
            r[f"train_{n}_numpy_baseline"],
            "numpy, no jit",
            note=f"loss gap jit - baseline {r[f'train_{n}_loss_gap']:.2e}; first call incl. "
            f"compile {r[f'train_{n}_first_call_incl_compile']:.2f} s",
        )
        for n in (40, 300)
    ]


def section_iteration(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import bench_learner

    r = bench_learner.bench_iteration()
    raw["iteration"] = r
    peers = bench_learner.bench_peer_labels()
    raw["peer_labels"] = peers
    out = [
        Figure(f"AL iteration, {k.removeprefix('iteration_')}", v, "s", target=("<=", 0.3))
        for k, v in r.items()
    ]
    base = r["iteration_prefmpc_random"]
    out += [
        Figure(
            f"time per label, {s} (mean of 40)",
            peers[f"label_{s}_mean"],
            "s",
            base,
            "AL iteration, prefmpc random",
            target=("<=", 0.3),
            note=f"max {peers[f'label_{s}_max']:.3f} s",
        )
        for s in ("glisp", "prefbo")
    ]
    return out


def section_human(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import bench_human

    from prefmpc_bringup.isolation import isolate

    isolate()
    r = bench_human.bench_page()
    raw["human_page"] = r
    (p50, p95), (l50, l95) = (bench_human.quantiles(r[k]) for k in ("shown_ms", "learner_ms"))
    base = "the learner's part: answer stored -> next query received"
    cycles = f"{len(r['shown_ms'])} answers of a {r['answers']}-answer run"
    return [
        Figure(
            "answer click -> next query shown, p95",
            p95,
            "ms",
            l95,
            f"{base}, p95",
            target=("<=", 300.0),
            note=f"{cycles}, headless Chromium; max {max(r['shown_ms']):.0f} ms",
        ),
        Figure(
            "answer click -> next query shown, p50",
            p50,
            "ms",
            l50,
            f"{base}, p50",
            note=f"median click -> the next query's state on the page "
            f"{bench_human.quantiles(r['state_ms'])[0]:.0f} ms, its drawing (4 plotly plots) "
            f"{bench_human.quantiles(r['draw_ms'])[0]:.0f} ms",
        ),
    ]


SEED_CALL = """
import json, resource, time
from prefmpc_learner.experiment.config import ExperimentConfig
from prefmpc_learner.experiment.seed import run_seed
t0 = time.perf_counter()
doc = run_seed(ExperimentConfig(seeds=({seed},)), {seed})
t = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({{"wall_s": t, "peak_mib": peak, "timing": doc["timing"]}}))
"""


def run_seed_process(seed: int, cache_dir: str) -> dict[str, Any]:
    """`run_seed` (every loop of the seed one after the other) timed in a fresh process set up
    as an experiment worker (one thread per pool, `prefmpc_learner.experiment._procenv.
    THREAD_ENV`) with JAX's compilation cache in ``cache_dir``."""
    import subprocess

    from prefmpc_learner.experiment._procenv import THREAD_ENV

    env = {**os.environ, **THREAD_ENV, "JAX_COMPILATION_CACHE_DIR": cache_dir}
    out = subprocess.run(
        [sys.executable, "-c", SEED_CALL.format(seed=seed)],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


SWEEP_CALL = """
import json, resource, sys, time
from prefmpc_learner.experiment.driver import run_experiment
from prefmpc_learner.experiment.config import ExperimentConfig
t0 = time.perf_counter()
doc = run_experiment(ExperimentConfig(seeds=tuple(range({n}))), {jobs}, scheduler={scheduler!r},
                     progress=False)
t = time.perf_counter() - t0
timing = doc["timing"]
per_seed = [v["total"] for v in timing["per_seed_s"].values()]
own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({{"wall_s": t, "per_seed_s": per_seed, "self_mib": own,
                  "workers": timing["workers"], "missing": timing["loops"]["missing"]}}))
"""


def run_sweep_process(n: int, jobs: int | None, scheduler: str = "local") -> dict[str, Any]:
    """`run_experiment` of the default experiment on seeds 0..n-1 in a fresh process of its own
    (its peak memory its own): ``jobs`` local workers, or a running cluster's ``scheduler``."""
    import subprocess

    code = SWEEP_CALL.format(n=n, jobs=jobs, scheduler=scheduler)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    r = json.loads(done.stdout.strip().splitlines()[-1])
    if r["missing"]:
        raise RuntimeError(f"the {n}-seed sweep missed {r['missing']} loops: {done.stderr}")
    return r


def _busy(r: dict[str, Any], workers: int) -> float:
    """The fraction of the workers' time spent in loops: the sum of the loops' wall times over
    workers x the sweep's wall time."""
    return sum(r["per_seed_s"]) / (workers * r["wall_s"])


def section_seed(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import tempfile

    from prefmpc_learner.config.al_config import ALConfig
    from prefmpc_learner.loop.drive import BatchSimulator, run_direct
    from prefmpc_plant.model import oscillating_masses

    seed, jobs = 0, 2
    with tempfile.TemporaryDirectory(prefix="prefmpc-jax-") as cache:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = cache
        try:
            cold = run_seed_process(seed, cache)  # compiles, and fills the empty cache
            warm = run_seed_process(seed, cache)
            sweep = run_sweep_process(1, jobs)
        finally:
            del os.environ["JAX_COMPILATION_CACHE_DIR"]
    raw["run_seed"] = {"cold": cold, "warm": warm, "sweep": sweep}
    out = [
        Figure(
            f"one seed (both recipes, every AL strategy), a sweep on {jobs} local workers",
            sweep["wall_s"],
            "s",
            warm["wall_s"],
            "its loops one after the other (run_seed, a worker-like process)",
            target=("<=", 4.0),
            note="8 loops + best C^0 as tasks, the cluster's start included; compilation "
            "cache warm",
        ),
        Figure(
            "one seed, run_seed (its loops one after the other), compilation cache warm",
            warm["wall_s"],
            "s",
            cold["wall_s"],
            "same, empty cache (with its compilation)",
            note="8 runs + best C^0 + test states and curves, batched simulator; "
            "a fresh process each, set up as an experiment worker",
        ),
    ]
    plant = oscillating_masses()
    cfg = ALConfig.flat(seed=seed)
    _, t_batch = timed(lambda: run_direct(cfg, plant, simulator=BatchSimulator(plant, 30)))
    t_step = None
    if not quick:
        _, t_step = timed(lambda: run_direct(cfg, plant))
    raw["run_direct"] = {"batch_s": t_batch, "per_step_s": t_step}
    out.append(
        Figure(
            "one seed, run_direct (the default recipe)",
            t_batch,
            "s",
            t_step,
            "same, per-step MPC" if t_step is not None else "skipped (--quick)",
        )
    )
    return out


def _dask_cluster(workers: int) -> tuple[str, list[Any]]:
    """A `dask scheduler` and ``workers`` single-threaded `dask worker` processes on the
    loopback interface, as docs/sweeps.md starts them: (address, processes)."""
    import subprocess
    import tempfile
    import time

    dask = str(Path(sys.executable).parent / "dask")
    info = Path(tempfile.mkdtemp(prefix="prefmpc-dask-")) / "scheduler.json"
    quiet = subprocess.DEVNULL
    scheduler = ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
    procs = [subprocess.Popen([dask, *scheduler, "--scheduler-file", str(info)], stdout=quiet,
                              stderr=quiet)]  # fmt: skip
    deadline = time.monotonic() + 60
    while not info.exists():
        if time.monotonic() > deadline:
            raise RuntimeError("the dask scheduler did not start")
        time.sleep(0.1)
    address = json.loads(info.read_text())["address"]
    worker = ["worker", address, "--nthreads", "1", "--nworkers", str(workers), "--no-dashboard"]
    procs.append(subprocess.Popen([dask, *worker], stdout=quiet, stderr=quiet))
    return address, procs


def section_seeds(raw: dict[str, Any], quick: bool) -> list[Figure]:
    """The default experiment on 10 and 20 seeds as sweeps on 2 local workers, each in a fresh
    process of its own, beside the sum of its loops' times (sequential); the peak memory of
    each worker; the scheduler's overhead: the workers' idle fraction, and the 10 seeds on a
    `dask scheduler` with 2 `dask worker` processes against ``--jobs 2``."""
    jobs, out = 2, []
    sizes = ((2, None), (4, None)) if quick else ((10, 60.0), (20, 120.0))
    runs = {}
    for n, target in sizes:
        r = runs[n] = run_sweep_process(n, jobs)
        raw[f"seeds_{n}"] = {**r, "jobs": jobs}
        per_seed = r["per_seed_s"]
        out.append(
            Figure(
                f"{n} seeds (both recipes), a sweep on {jobs} local workers",
                r["wall_s"],
                "s",
                sum(per_seed),
                "sequential est. (sum of its loops' times)",
                target=("<=", target) if target else None,
                note=f"mean loops' time per seed {sum(per_seed) / len(per_seed):.2f} s; "
                f"workers busy {_busy(r, jobs):.1%} of the wall time",
            )
        )
    n_small, n_large = sizes[0][0], sizes[1][0]
    large = runs[n_large]
    peaks = [w["peak_mib"] for w in large["workers"].values()]
    out.append(
        Figure(
            f"peak memory per worker ({n_large} seeds)",
            max(peaks),
            "MiB",
            note=f"each of its {len(peaks)} workers: "
            + ", ".join(f"{p:.0f}" for p in sorted(peaks))
            + f" MiB; the driver's process {large['self_mib']:.0f} MiB",
        )
    )
    out.append(
        Figure(
            f"peak memory, experiment ({n_large} seeds)",
            large["self_mib"] + sum(peaks),
            "MiB",
            target=("<=", 2048.0),
            note="its process + the sum of its workers' peaks",
        )
    )
    address, procs = _dask_cluster(jobs)
    try:
        remote = run_sweep_process(n_small, None, address)
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=60)
    raw[f"seeds_{n_small}_remote"] = remote
    local = runs[n_small]
    out.append(
        Figure(
            f"{n_small} seeds on a running cluster (dask scheduler + {jobs} dask workers)",
            remote["wall_s"],
            "s",
            local["wall_s"],
            f"--jobs {jobs} (the local cluster), same seeds",
            target=("<=", 1.05 * local["wall_s"]),
            note="target: within 5% of --jobs; workers busy "
            f"{_busy(remote, jobs):.1%} of the wall time",
        )
    )
    out.append(
        Figure(
            f"scheduler overhead, {n_large} seeds on {jobs} local workers",
            1.0 - _busy(large, jobs),
            "x",
            target=("<=", 0.05),
            note="the workers' idle fraction of the sweep's wall time: 1 - (sum of the loops' "
            "times) / (workers x wall), with the cluster's start and the last loops' tail",
        )
    )
    return out


def section_graph(raw: dict[str, Any], quick: bool) -> list[Figure]:
    import bench_graph

    from prefmpc_bringup.isolation import isolate

    isolate()
    # 60 pool pairs also with --quick (a shorter run weighs the fixed start-up costs more)
    r = bench_graph.run(60, rounds=1 if quick else 3)
    raw["graph"] = r
    rows = [  # figure, its key, the executor of its ping-pong baseline, target
        ("graph ticks/s, one process", "graph_single", "single", (">=", 1000.0)),
        ("graph ticks/s, events executor", "graph_events", "events", None),
        ("graph ticks/s, --processes", "graph_processes", "single", None),
    ]
    baseline = "bare rclpy ping-pong, {} executor"
    rounds = f"median of {r['rounds']} rounds"
    out = [
        Figure(
            name,
            r[key],
            "/s",
            r[f"pingpong_{ex}"],
            baseline.format(ex),
            True,
            target,
            note=f"{rounds}; per-round ratio {r[f'{key}_ratio']:.2f}",
        )
        for name, key, ex, target in rows
    ]
    out.append(
        Figure(
            "graph / ping-pong, one process",
            r["graph_single_ratio"],
            "x",
            target=(">=", 0.5),
            higher_is_better=True,
            note=f"per-round rate ratio, {rounds}; by CPU time per tick "
            f"{r['graph_single_cpu_ratio']:.2f} ({r['graph_single_cpu_us']:.0f} us per tick, "
            f"{r['pingpong_single_cpu_us']:.0f} us per round trip); against the lean ping-pong "
            f"(GraphNodes, no services: {r['pingpong_lean']:,.0f}/s) "
            f"{r['graph_single_ratio_lean']:.2f}",
        )
    )
    out.append(Figure("direct simulation steps/s", r["direct"], "/s", higher_is_better=True))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer MPC solves, no slow baselines")
    ap.add_argument("--only", default="", help=f"comma-separated subset of {','.join(SECTIONS)}")
    ap.add_argument("--json", metavar="PATH", help="write the figures as JSON to PATH")
    args = ap.parse_args(argv)
    chosen = [s.strip() for s in args.only.split(",") if s.strip()] or list(SECTIONS)
    unknown = sorted(set(chosen) - set(SECTIONS))
    if unknown:
        ap.error(f"unknown section(s) {unknown}; choose from {', '.join(SECTIONS)}")
    blas = blas_info()
    print(f"cpus: {os.cpu_count()}  BLAS: {json.dumps(blas)}", flush=True)
    raw: dict[str, Any] = {}
    figures: list[Figure] = []
    for name in SECTIONS:
        if name not in chosen:
            continue
        print(f"[{name}] ...", flush=True)
        new, t = timed(partial(globals()[f"section_{name}"], raw, args.quick))
        figures += new
        print(table(new), f"\n[{name}] {t:.1f} s\n", flush=True)
    print("=== summary ===")
    print(table(figures))
    if args.json:
        doc = {
            "figures": [f.as_dict() for f in figures],
            "raw": raw,
            "blas": blas,
            "quick": args.quick,
        }
        Path(args.json).write_text(json.dumps(doc, indent=2, default=float) + "\n")
        print(f"wrote {args.json}")
    missed = [f.name for f in figures if f.met is False]
    print("targets missed: " + (", ".join(missed) if missed else "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
