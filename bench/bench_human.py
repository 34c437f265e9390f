"""Benchmarks of the human labeller: what a person waits for between two queries.

`bench_page` (``make bench``, section ``human``): a whole `prefmpc run --labeler human` at the
default sizes (|D^0| = 20, 20 iterations: 40 answers) in one process, the human node in its
own, answered in headless Chromium by clicks on the page. The figure is the time from a click on
an answer to the next query drawn on the page (the page's own clock: `window.prefmpcTimings`),
p50 and p95 over the run; beside it, from the same run, the learner's part of that time: each
answer stored -> the next query received by the human node (the human node's store), which is
the AL iteration time (fit, evaluation episodes, selection) for the answers that end a round.

`run` (``python bench/bench_human.py [--queries N]``, a private ROS_DOMAIN_ID): the human node
alone, with a stand-in learner asking the next query as soon as a label arrives and a scripted
person answering on /prefmpc/answer the moment it appears on /prefmpc/pending: answer stored
(fsync), Compare response, next Compare request, query stored (fsync), published.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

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


def bench_page(answers: int = 40, timeout: float = 600.0) -> dict[str, Any]:
    """Click -> next query shown [ms] of every answer of a default run but the last, and the
    learner's answer -> next query [ms] from the same run (see the module docstring)."""
    import json
    import socket
    import threading
    import urllib.request

    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    from prefmpc_bringup.graph_run import RunSettings, run_in_process

    with socket.socket() as probe:  # a free port for the page
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with tempfile.TemporaryDirectory(prefix="bench-page-") as folder:
        out = Path(folder) / "run"
        settings = RunSettings(
            out=out, labeler="human", record=False,
            overrides={"human": {"port": port, "label_budget": answers}},
        )  # fmt: skip
        result: dict[str, Any] = {}

        def graph() -> None:
            try:
                result["summary"] = run_in_process(settings, lambda status: None)
            except Exception as exc:  # reported by the main thread
                result["error"] = exc

        runner = threading.Thread(target=graph, daemon=True)
        runner.start()
        options = webdriver.ChromeOptions()
        options.binary_location = "/usr/bin/chromium"
        for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,1000"):
            options.add_argument(flag)
        options.add_argument(f"--user-data-dir={Path(folder) / 'chromium'}")
        driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
        url = f"http://127.0.0.1:{port}/"
        deadline = time.monotonic() + timeout
        try:
            while True:  # the human node starts in its own process
                try:
                    urllib.request.urlopen(url + "api/state", timeout=1).read()
                    break
                except OSError:
                    if time.monotonic() > deadline or not runner.is_alive():
                        raise RuntimeError(f"no labelling page at {url}: {result}") from None
                    time.sleep(0.2)
            driver.get(url)
            answered = 0
            last = ""
            while answered < answers and time.monotonic() < deadline and runner.is_alive():
                shown = driver.find_element(By.ID, "query-id").text
                visible = driver.find_element(By.ID, "query").is_displayed()
                if not visible or shown == last:
                    time.sleep(0.005)
                    continue
                state = json.loads(urllib.request.urlopen(url + "api/state", timeout=5).read())
                pair = state["current"]
                side = (
                    "first"
                    if sum(pair["first"]["norm"]) <= sum(pair["second"]["norm"])
                    else ("second")
                )  # a person who likes the smaller outputs
                driver.find_element(By.ID, f"answer-{side}").click()
                last = shown
                answered += 1
            runner.join(timeout=max(deadline - time.monotonic(), 1.0))
            timings = driver.execute_script("return window.prefmpcTimings.shown")
        finally:
            driver.quit()
        if "error" in result:
            raise RuntimeError(f"the run failed: {result['error']!r}")
        if runner.is_alive():
            raise RuntimeError(f"the run did not end within {timeout} s ({answered} answers)")
        events = [
            json.loads(line) for line in (out / "human_queries.jsonl").read_text().splitlines()
        ]
    learner_ms = [
        1e3 * (query["received"] - answer["answered_at"])
        for answer, query in zip(
            [e for e in events if e["event"] == "answer"][:-1],
            [e for e in events if e["event"] == "query"][1:],
            strict=True,
        )
    ]
    return {
        "shown_ms": [t["ms"] for t in timings],
        "state_ms": [t["state_ms"] for t in timings],  # click -> the next query's state arrives
        "draw_ms": [t["draw_ms"] for t in timings],  # that state -> drawn
        "learner_ms": learner_ms,
        "answers": answered,
        "n_labels": result["summary"]["metrics"]["n_labels"],
    }


def quantiles(values: list[float]) -> tuple[float, float]:
    """(p50, p95) of `values`."""
    return float(np.quantile(values, 0.5)), float(np.quantile(values, 0.95))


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
