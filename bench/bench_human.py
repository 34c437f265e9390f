"""Benchmark of the human node: a label's answer -> the next query ready for the person.

Run ``python bench/bench_human.py [--queries N]`` with a private ROS_DOMAIN_ID. The human node
runs in its own process, as `prefmpc run --labeler human` starts it; in this process a stand-in
learner asks the next query as soon as a label arrives, and a scripted person answers each query
on /prefmpc/answer the moment it appears on /prefmpc/pending. The figure is the time from
sending an answer to receiving the PendingSet with the next query: answer stored (fsync),
Compare response, next Compare request, query stored (fsync), published. Target: median <= 0.3 s.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from prefmpc_common import names, qos
from prefmpc_msgs.msg import PendingSet, Trajectory
from prefmpc_msgs.srv import Answer, Compare
from prefmpc_plant.model import DEFAULT_PLANT, make_plant

TARGET = 0.3
PLANT = make_plant(DEFAULT_PLANT, 0.0)


def _trajectory(rng: np.random.Generator, x0: np.ndarray, side: int, steps: int = 30):
    nx, nu = PLANT.A.shape[0], PLANT.B.shape[1]
    x = rng.normal(scale=0.1, size=(steps + 1, nx))
    x[0] = x0
    u = rng.uniform(-2.0, 2.0, size=(steps, nu))
    return Trajectory(
        nx=nx, nu=nu, steps=steps, x=x.ravel().tolist(), u=u.ravel().tolist(),
        x0=x0.tolist(), controller=f"c{side}", theta_version=1,
    )  # fmt: skip


def _pair(index: int) -> tuple[Trajectory, Trajectory]:
    """Two trajectories of the default plant from one random x0 (like the learner's)."""
    rng = np.random.default_rng(index)
    x0 = rng.uniform(-0.2, 0.2, size=(PLANT.A.shape[0],))
    return _trajectory(rng, x0, 0), _trajectory(rng, x0, 1)


class Bench(Node):
    """Stand-in learner (asks the next query when a label arrives) and scripted answerer."""

    def __init__(self, context: Context, queries: int) -> None:
        super().__init__("bench_human", context=context)
        self.compare = self.create_client(Compare, names.COMPARE_SERVICE)
        self.answer = self.create_client(Answer, names.ANSWER_SERVICE)
        self.create_subscription(PendingSet, names.PENDING_TOPIC, self.on_pending, qos.PENDING_QOS)
        self.queries, self.asked, self.labels = queries, 0, 0
        self.answered: set[str] = set()
        self.sent_at: float | None = None
        self.latencies: list[float] = []

    def ask_next(self) -> None:
        first, second = _pair(self.asked)
        request = Compare.Request(query_id=f"bench/{self.asked}", first=first, second=second)
        self.asked += 1
        self.compare.call_async(request).add_done_callback(self.on_label)

    def on_label(self, future) -> None:
        self.labels += 1
        if self.asked < self.queries:
            self.ask_next()

    def on_pending(self, msg: PendingSet) -> None:
        fresh = [q.query_id for q in msg.queries if q.query_id not in self.answered]
        if not fresh:
            return
        now = time.perf_counter()
        if self.sent_at is not None:
            self.latencies.append(now - self.sent_at)
        self.answered.add(fresh[0])
        self.sent_at = time.perf_counter()
        self.answer.call_async(Answer.Request(query_id=fresh[0], choice=Answer.Request.FIRST))


def run(queries: int) -> list[float]:
    """Latencies [s] of `queries` - 1 answer -> next-query cycles."""
    with tempfile.TemporaryDirectory(prefix="bench-human-") as folder:
        store = Path(folder) / "q.jsonl"
        human = subprocess.Popen(
            [str(Path(sys.executable).with_name("human")), "--ros-args",
             "-p", f"store:={store}", "-p", "web:=false"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        context = Context()
        rclpy.init(context=context)
        executor = SingleThreadedExecutor(context=context)
        node = Bench(context, queries)
        executor.add_node(node)
        try:
            if not node.compare.wait_for_service(timeout_sec=30.0):
                raise RuntimeError("the human node did not start")
            node.ask_next()
            deadline = time.monotonic() + 60.0 + queries
            while node.labels < queries and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            return node.latencies
        finally:
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown()
            rclpy.shutdown(context=context)
            human.terminate()
            human.wait(timeout=15)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=50)
    latencies = run(parser.parse_args().queries)
    median = statistics.median(latencies)
    p90 = float(np.quantile(latencies, 0.9))
    print(
        f"label -> next query ready: median {median * 1e3:.1f} ms, p90 {p90 * 1e3:.1f} ms, "
        f"max {max(latencies) * 1e3:.1f} ms over {len(latencies)} cycles (target <= {TARGET} s)"
    )
    return 0 if median <= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
