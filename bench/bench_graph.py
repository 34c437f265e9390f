"""Closed-loop lockstep ticks per second through the graph, each beside its baseline measured in
the same round, right before it.

- graph: the learner building C^0's trajectories (n episodes x 30 ticks of plant -> MPC ->
  plant, every message recorded), timed from its "building" status to its "waiting for labels"
  status; in one process (per executor kind) and with one OS process per node;
- bare rclpy ping-pong (the baseline of issue #12): two default rclpy nodes
  (`rclpy.create_node`: parameter services, type-description service, QoS-event handlers)
  bouncing a Float64MultiArray on one executor; a lockstep tick needs two callbacks (MPC, plant),
  as a round trip does;
- lean ping-pong: the same with two `GraphNode`s without those services, as the one-process
  graph's nodes are: the ceiling of any lockstep loop of two rclpy callbacks on this executor;
- direct: the same closed loop with `simulate` (no ROS).

Every figure runs in a fresh process (EventsExecutor runs have hung in a process that ran other
executors before; a hang reads as NaN). This machine is shared, so rates move by 2x between
minutes: a round measures each baseline right before its figure, the ratio is taken per round,
and the table gives the median over rounds (rates: the median too). Besides the wall-clock rates
the one-process figures give the process CPU time per tick (per round trip for the ping-pongs),
which load moves less.

Run: `.venv/bin/python bench/bench_graph.py [--rounds 3] [--pool 60]` (it claims a private ROS
domain for itself).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from prefmpc_bringup.isolation import isolate

SIZES = {"iterations": 0, "n_initial": 5, "n_eval": 2, "n_controllers": 10}


def graph_ticks(
    n_pool: int, *, processes: bool = False, executor: str = "single"
) -> dict[str, float]:
    """Ticks per second (and CPU us per tick of this process) of the C^0 trajectory phase of a
    learner run through the graph."""
    from prefmpc_bringup.graph_run import RunSettings, run_in_process, run_in_processes

    marks: dict[str, tuple[float, float]] = {}

    def on_status(msg) -> None:
        marks.setdefault(msg.message, (time.perf_counter(), time.process_time()))

    with tempfile.TemporaryDirectory(prefix="prefmpc-bench-graph-") as out:
        settings = RunSettings(out=Path(out), overrides={"learner": {**SIZES, "n_pool": n_pool}})
        settings.executor = executor
        summary = (run_in_processes if processes else run_in_process)(settings, on_status)
    (wall0, cpu0), (wall1, cpu1) = marks["building C^0 trajectories"], marks["waiting for labels"]
    episodes = SIZES["n_initial"] + n_pool  # D^0 and pool pairs: two trajectories each
    ticks = 2 * episodes * summary["config"]["n_steps"]
    cpu = math.nan if processes else 1e6 * (cpu1 - cpu0) / ticks
    return {"rate": ticks / (wall1 - wall0), "cpu_us": cpu}


def pingpong_rate(seconds: float, executor: str = "single", lean: bool = False) -> dict[str, float]:
    """Round trips per second (and CPU us per round trip) between two nodes in one process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from prefmpc_bringup.graph_run import make_executor
    from prefmpc_common.node import GraphNode
    from prefmpc_common.qos import STREAM_QOS

    context = Context()
    rclpy.init(context=context)
    ex = make_executor(executor, context)
    ping: Node
    pong: Node
    if lean:
        kw: dict[str, Any] = {"start_parameter_services": False}
        kw["parameter_overrides"] = [Parameter("start_type_description_service", value=False)]
        ping, pong = (GraphNode(name, context=context, **kw) for name in ("ping", "pong"))
    else:
        ping = rclpy.create_node("ping", context=context)
        pong = rclpy.create_node("pong", context=context)
    try:
        for node in (ping, pong):
            ex.add_node(node)
        to_pong = ping.create_publisher(Float64MultiArray, "/bench/ping", STREAM_QOS)
        to_ping = pong.create_publisher(Float64MultiArray, "/bench/pong", STREAM_QOS)
        count = [0]
        deadline = [0.0]
        done = rclpy.task.Future()

        def on_pong(msg) -> None:
            count[0] += 1
            if time.perf_counter() < deadline[0]:
                to_pong.publish(msg)
            elif not done.done():
                done.set_result(None)

        pong.create_subscription(Float64MultiArray, "/bench/ping", to_ping.publish, STREAM_QOS)
        ping.create_subscription(Float64MultiArray, "/bench/pong", on_pong, STREAM_QOS)
        while to_pong.get_subscription_count() == 0 or to_ping.get_subscription_count() == 0:
            ex.spin_once(timeout_sec=0.05)
        start, cpu0 = time.perf_counter(), time.process_time()
        deadline[0] = start + seconds
        to_pong.publish(Float64MultiArray(data=[0.0] * 6))
        ex.spin_until_future_complete(done)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
        return {"rate": count[0] / wall, "cpu_us": 1e6 * cpu / count[0]}
    finally:
        for node in (ping, pong):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()
        rclpy.shutdown(context=context)


def direct_rate(n_episodes: int) -> float:
    """Closed-loop steps per second of the core's `simulate` with the MPC (no ROS)."""
    import numpy as np

    from prefmpc_learner.loop.problem import random_diagonal_theta
    from prefmpc_learner.trajectory import simulate
    from prefmpc_mpc.mpc import MPC
    from prefmpc_plant.model import oscillating_masses

    plant = oscillating_masses()
    rng = np.random.default_rng(0)
    mpc = MPC(plant, random_diagonal_theta(plant.nx, plant.nu, rng))
    x0 = plant.sample_x0(rng, n_episodes)
    start = time.perf_counter()
    for x in x0:
        simulate(plant, mpc, x, 30)
    return n_episodes * 30 / (time.perf_counter() - start)


def in_subprocess(call: str, timeout: float) -> dict[str, float]:
    """`call` (an expression of this module) in a fresh Python process; NaN if it hangs."""
    code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import bench_graph; "
    code += f"import json; print(json.dumps(bench_graph.{call}))"
    try:
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout
        )
        return json.loads(out.stdout.strip().splitlines()[-1])
    except (subprocess.TimeoutExpired, IndexError, ValueError):
        return {"rate": math.nan, "cpu_us": math.nan}


# figure -> (its baseline, target ticks/s or None), in the order of a round
ROWS = {
    "graph_single": ("pingpong_single", 1000.0),
    "graph_events": ("pingpong_events", 1000.0),
    "graph_processes": ("pingpong_single", None),
}
CALLS = {
    "pingpong_single": "pingpong_rate({seconds}, 'single')",
    "pingpong_lean": "pingpong_rate({seconds}, 'single', lean=True)",
    "graph_single": "graph_ticks({n_pool}, executor='single')",
    "pingpong_events": "pingpong_rate({seconds}, 'events')",
    "graph_events": "graph_ticks({n_pool}, executor='events')",
    "graph_processes": "graph_ticks({n_pool}, processes=True)",
}


def _median(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return statistics.median(finite) if finite else math.nan


def run(n_pool: int = 60, seconds: float = 2.0, rounds: int = 3) -> dict[str, Any]:
    """Every figure of this benchmark, `rounds` times in the order of CALLS (each baseline right
    before its figure); medians of the rates, CPU times and per-round ratios."""
    timeout = 120.0
    per_round = [
        {
            name: in_subprocess(call.format(seconds=seconds, n_pool=n_pool), timeout)
            for name, call in CALLS.items()
        }
        for _ in range(rounds)
    ]
    out: dict[str, Any] = {"rounds": rounds, "n_pool": n_pool, "per_round": per_round}
    for name in CALLS:
        out[name] = _median([r[name]["rate"] for r in per_round])
        out[f"{name}_cpu_us"] = _median([r[name]["cpu_us"] for r in per_round])
    for name, (base, _) in ROWS.items():
        out[f"{name}_ratio"] = _median([r[name]["rate"] / r[base]["rate"] for r in per_round])
    out["graph_single_ratio_lean"] = _median(
        [r["graph_single"]["rate"] / r["pingpong_lean"]["rate"] for r in per_round]
    )
    out["graph_single_cpu_ratio"] = out["pingpong_single_cpu_us"] / out["graph_single_cpu_us"]
    out["direct"] = direct_rate(200)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pool", type=int, default=60, help="pool pairs to simulate")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of every figure")
    args = parser.parse_args()
    print(f"ROS domain {isolate()} (private, localhost)")
    f = run(args.pool, rounds=args.rounds)
    print(f"medians over {f['rounds']} rounds; ratio = per-round rate / its baseline's rate")
    print(f"{'figure':16s} {'per s':>7s} {'CPU us':>7s}  {'baseline':16s} {'ratio':>6s}  target")
    for name in CALLS:
        base, target = ROWS.get(name, (None, None))
        ratio = f"{f[f'{name}_ratio']:6.2f}" if base else "     -"
        met = "-" if target is None else f">= {target:,.0f}: {'yes' if f[name] >= target else 'NO'}"
        print(
            f"{name:16s} {f[name]:7,.0f} {f[f'{name}_cpu_us']:7.0f}  {base or '-':16s} {ratio}"
            f"  {met}"
        )
    print(f"direct (no ROS)  {f['direct']:7,.0f} steps/s")
    print(
        f"graph_single / pingpong_lean: {f['graph_single_ratio_lean']:.2f}; CPU per round trip /"
        f" CPU per tick (pingpong_single / graph_single): {f['graph_single_cpu_ratio']:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
