"""The learner node: the core's AL loop (`ALLoop`) with every trajectory made by the graph.

A trajectory is one episode: the controller's theta published as a new version on /mpc/theta
(acknowledged on /mpc/theta_status), a reset of the plant, and the plant's record of the
episode on /plant/episode, which counts only if every input came from that version (so every
trajectory is attributable to one theta; a restarted plant or MPC costs a rerun, not a wrong
trajectory). Labels come from /prefmpc/compare and are stored durably before they count, so a
run whose learner died resumes without asking a label twice.

Nothing here blocks: episodes, acknowledgements and labels are futures awaited in one
coroutine, so the executor serves every other node meanwhile. A retraining runs in the
executor's thread: rclpy 7.1.6's EventsExecutor deadlocks when a Python worker thread completes
a future, and nothing needs the learner during one (the lockstep plant idles).
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.task import Future, Task

from prefmpc_common import names, qos
from prefmpc_common.durable_log import DurableLog
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import interrupt_once, interrupted_start, quiet_cleanup
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.config.settings import AL_SETTINGS, DEFAULT_STRATEGY, GRAPH_STRATEGIES
from prefmpc_learner.episode_record import EpisodeRecord, MalformedEpisodeError
from prefmpc_learner.jsonio import jsonable
from prefmpc_learner.loop.al_loop import ALLoop
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import split_generators
from prefmpc_learner.loop.requests import IterationRecord, SimTask, SimulateRequest
from prefmpc_learner.messages import trajectory_message
from prefmpc_learner.registries import STRATEGIES
from prefmpc_mpc.messages import theta_message
from prefmpc_mpc.theta import Theta
from prefmpc_msgs.msg import Episode, LearnerStatus, ObjectiveParams
from prefmpc_msgs.srv import Compare, ResetEpisode
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig

WATCHDOG_MIN_DELAY = 0.005  # s: the watchdog fires at the earliest deadline, at most this often
LABELS = {
    Compare.Response.PREFER_FIRST: 1.0,
    Compare.Response.PREFER_SECOND: 0.0,
    Compare.Response.TIE: 0.5,  # trained as a soft label p = 0.5 (see the README)
}


class GraphError(RuntimeError):
    """The graph did not do what the learner needs (a refused reset, a rejected theta, ...)."""


class TimedOutError(GraphError):
    """Nothing came within the timeout (a node died and is being restarted, or is gone)."""


def summary_dict(
    config: ALConfig, strategy: str, history: list[IterationRecord], extra: dict[str, Any]
) -> dict[str, Any]:
    """summary.json: the final theta ({"Q","R","P"}), its metrics, the history and the config."""
    final = history[-1]
    return {
        "strategy": strategy,
        "theta": final.theta.to_dict(),
        "metrics": {
            "iteration": final.iteration,
            "n_labels": final.n_labels,
            "loss": final.loss,
            "eval_settling": final.eval_settling.tolist(),
            "eval_mean_settling": float(np.mean(final.eval_settling)),
            "eval_max_settling": int(np.max(final.eval_settling)),
            "eval_max_u": final.eval_max_u.tolist(),
            "stability": dict(final.stability),
            "unstable_thetas": sum(not h.stability["stable"] for h in history),
        },
        "history": [record.as_dict() for record in history],
        "config": jsonable(config.to_flat()),
        **extra,
    }


def _int(text: str, low: int = 0, high: int = 1_000_000) -> ParameterDescriptor:
    return ParameterDescriptor(
        description=text,
        read_only=True,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
    )


class LearnerNode(GraphNode):
    """Drives one AL run of one strategy through the plant, the MPC and the labeller."""

    def __init__(self, **kwargs) -> None:
        super().__init__("learner", **kwargs)
        p = self.declare_parameter
        self.strategy = self.declare(
            "strategy", DEFAULT_STRATEGY, f"one of {GRAPH_STRATEGIES} or package.module:Class"
        )
        strategy = STRATEGIES.load(self.strategy)
        if not getattr(strategy, "in_graph", True):
            raise ValueError(f"strategy must be one of {GRAPH_STRATEGIES}, got {self.strategy!r}")
        self.config = self.declare_dataclass(ALConfig, AL_SETTINGS, strategies=(self.strategy,))
        plant_config = self.declare_dataclass(PlantConfig, PLANT_SETTINGS)
        text = lambda description: ParameterDescriptor(description=description, read_only=True)  # noqa: E731
        output = p("output_dir", "", text("folder for labels.jsonl and summary.json")).value
        self.episode_timeout = p("episode_timeout", 30.0, text("wall seconds per episode")).value
        self.label_timeout = p("label_timeout", 0.0, text("wall seconds per label; 0 = wait")).value
        self.label_resend = p(
            "label_resend", 10.0, text("resend an unanswered query after this many s; 0 = never")
        ).value
        self.max_attempts = p("max_attempts", 3, _int("tries of an episode or label", 1)).value
        resume = p(
            "resume", False, text("reuse the labels in output_dir/labels.jsonl, ask none again")
        ).value
        self.theta_subscribers = p(
            "theta_subscribers",
            1,
            _int("start once this many nodes subscribe /mpc/theta (the MPC, a recorder)", 1),
        ).value

        self.plant = plant_config.plant()
        rng = np.random.default_rng(self.config.sizes.seed)
        problem, generators = split_generators(self.config, self.plant, rng)
        self.loop: ALLoop = make_loop(
            problem, self.strategy, self.config, generators[self.strategy]
        )
        # history entries to come: one per iteration, or a peer's one per label
        peer = getattr(strategy, "peer", False)
        sizes = self.config.sizes
        self.steps = sizes.label_budget if peer else sizes.iterations
        self.output = Path(output) if output else None
        self.labels = DurableLog(self.output / "labels.jsonl") if self.output else None
        if resume and self.labels is None:
            raise ValueError("resume needs output_dir (the run's labels.jsonl)")
        # query id -> its durable label, from the run being resumed (each used once, in order)
        self.stored_labels = (
            {r["query_id"]: r for r in self.labels.load()} if resume and self.labels else {}
        )
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.version = 0
        self.mpc_version = 0  # the newest theta version the MPC reported using
        self.active_controller: str | None = None
        self.episode_id = 0
        self.episode_steps = 0
        self.episode_done: Future | None = None
        self.episode_of: dict[tuple[str, str], int] = {}  # trajectory key -> its episode id
        self.acks: dict[int, Future] = {}
        self.counts = {
            "episodes": 0, "reruns": 0, "ticks": 0, "labels": 0, "queries": 0, "reused_labels": 0
        }  # fmt: skip
        self.done = Future()
        self.run_task: Task | None = None
        self.started = time.monotonic()

        self.theta_pub = self.create_publisher(ObjectiveParams, names.THETA_TOPIC, qos.LATCHED_QOS)
        self.status_pub = self.create_publisher(
            LearnerStatus, names.LEARNER_STATUS_TOPIC, qos.LATCHED_QOS
        )
        self.create_subscription(Episode, names.EPISODE_TOPIC, self.on_episode, qos.STREAM_QOS)
        self.create_subscription(
            DiagnosticStatus, names.THETA_STATUS_TOPIC, self.on_theta_status, qos.LATCHED_QOS
        )
        self.reset_client = self.create_client(ResetEpisode, names.RESET_SERVICE)
        self.compare_client = self.create_client(Compare, names.COMPARE_SERVICE)
        self.start_timer = self.create_timer(0.0, self.on_start, clock=self.steady)
        # One steady timer serves every sleep and timeout (no timer created per wait); it is
        # armed for the earliest deadline only, so it costs the executor nothing meanwhile.
        self.deadlines: list[tuple[float, Future, Exception | None]] = []
        self.watchdog = self.create_timer(WATCHDOG_MIN_DELAY, self.on_watchdog, clock=self.steady)
        self.watchdog.cancel()

    # ---- callbacks ---------------------------------------------------------------------------
    def on_start(self) -> None:
        self.start_timer.cancel()
        # Keep a reference: an executor may hold tasks weakly, and a collected task never resumes.
        executor = self.executor
        assert executor is not None  # a timer callback runs on the node's executor
        self.run_task = executor.create_task(self.run())

    def on_episode(self, msg: Episode) -> None:
        """The plant's record of the episode being run (others are ignored)."""
        done = self.episode_done
        if done is None or done.done() or msg.episode_id != self.episode_id:
            return
        self.counts["episodes"] += 1
        self.counts["ticks"] += self.episode_steps
        try:
            record = EpisodeRecord.from_flat(
                msg.episode_id,
                self.episode_steps,
                self.plant.nx,
                self.plant.nu,
                msg.x,
                msg.u,
                msg.theta_versions,
            )
        except MalformedEpisodeError as exc:
            done.set_exception(exc)
            return
        done.set_result(record)

    def on_theta_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        try:
            version = int(values.get("version", -1))
        except ValueError:
            self.get_logger().warning(f"theta status ignored: version {values['version']!r:.40}")
            return
        active = values.get("active_version", "")
        if msg.name == "mpc/theta" and active.isdecimal() and int(active) < 2**31:
            self.mpc_version = max(self.mpc_version, int(active))
        future = self.acks.get(version)
        if future is not None and not future.done():
            future.set_result(msg)

    # ---- the run -----------------------------------------------------------------------------
    async def run(self) -> None:
        """The AL loop, driven through the graph; sets `self.done` with the summary."""
        try:
            await self.wait_for_graph()
            self.publish_status(LearnerStatus.STATE_INITIALIZING, "building C^0 trajectories")
            seen = 0
            while (request := self.loop.next_request()) is not None:
                if isinstance(request, SimulateRequest):
                    for task in sorted(request.tasks, key=lambda t: t.key):
                        trajectory = await self.run_episode(task)
                        self.loop.tell_trajectory(task.key, trajectory)
                else:
                    self.publish_status(LearnerStatus.STATE_QUERYING, "waiting for labels")
                    for label_task in request.tasks:
                        label = await self.ask(label_task)
                        self.loop.tell_label(label_task.pair_id, label)
                while seen < len(self.loop.history):
                    await self.publish_learned(self.loop.history[seen])
                    seen += 1
            summary = self.summary()
            if self.output is not None:
                path = self.output / "summary.json"
                path.write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
            self.publish_status(LearnerStatus.STATE_DONE, "done")
            self.done.set_result(summary)
        except Exception as exc:  # the run is over: report why, keep the node alive
            self.get_logger().error(f"AL run stopped: {exc!r}")
            self.publish_status(LearnerStatus.STATE_ERROR, f"stopped: {exc!r}")
            self.done.set_exception(exc)

    async def wait_for_graph(self) -> None:
        """Wait until the plant, the labeller, the MPC (and a recorder, when expected) are there."""
        for client in (self.reset_client, self.compare_client):
            while not client.service_is_ready():
                await self.sleep(0.05)
        while self.theta_pub.get_subscription_count() < self.theta_subscribers:
            await self.sleep(0.05)

    async def run_episode(self, task: SimTask):
        """One trajectory of `task` through the graph, from the plant's record of the episode;
        an episode with mixed theta versions, whose record does not fit, or lost, is rerun (the
        theta published again first when the MPC may have lost it: a restarted MPC answers
        with version 0 until the latched theta reaches it)."""
        controller, state_id = task.key
        purpose = self.purpose(state_id)
        for attempt in range(1, self.max_attempts + 1):
            try:
                version = await self.activate(controller, task.theta, task.iteration)
            except TimedOutError as exc:  # no MPC to acknowledge it: restarting, or gone
                problem = f"found no MPC ({exc})"
                self.count_rerun(controller, state_id, problem, attempt)
                continue
            self.episode_id += 1
            self.episode_steps = task.n_steps
            self.episode_done = Future()
            request = ResetEpisode.Request(
                episode_id=self.episode_id,
                x0=task.x0.tolist(),
                horizon=task.n_steps,
                purpose=f"{purpose} {controller} {state_id}",
            )
            try:
                response = await self.within(
                    self.reset_client.call_async(request), self.episode_timeout, "plant reset"
                )
                if not response.accepted:
                    raise GraphError(f"plant refused episode {self.episode_id}: {response.reason}")
                record = await self.within(self.episode_done, self.episode_timeout, "episode")
            except MalformedEpisodeError as exc:
                problem = f"sent a record that does not fit: {exc}"
            except TimedOutError as exc:  # a plant or MPC that died: the episode is lost
                problem = f"was lost ({exc})"
                self.active_controller = None
            else:
                mixed = record.mixed_versions(version)
                if not mixed:
                    self.episode_of[task.key] = self.episode_id
                    return record.trajectory(controller, version)
                problem = f"saw theta versions {mixed} besides {version}"
                if 0 in mixed:  # controls without a theta: an MPC that restarted
                    self.active_controller = None
            self.count_rerun(controller, state_id, f"episode {self.episode_id} {problem}", attempt)
        raise GraphError(
            f"{controller} on {state_id}: no clean episode in {self.max_attempts} attempts"
        )

    def count_rerun(self, controller: str, state_id: str, problem: str, attempt: int) -> None:
        self.counts["reruns"] += 1
        self.get_logger().warning(
            f"({controller}, {state_id}) {problem}; rerun {attempt}/{self.max_attempts}"
        )

    def purpose(self, state_id: str) -> str:
        if state_id in self.loop.problem.eval_states:
            return "evaluation"
        return "synthesis" if "/" in state_id else "pool"

    async def activate(self, controller: str, theta: Theta, iteration: int) -> int:
        """Make `controller`'s theta the MPC's current one; returns its version."""
        if controller == self.active_controller:
            return self.version
        strategy = "c0" if iteration < 0 else f"{self.strategy}:candidate"
        return await self.publish_theta(theta, controller, strategy, iteration)

    async def publish_theta(self, theta: Theta, controller: str, strategy: str, k: int) -> int:
        """Publish a theta as a version newer than any the MPC has used (a restarted learner
        starts above the MPC's), and wait for the MPC's acknowledgement."""
        for attempt in (1, 2):
            self.version = max(self.version, self.mpc_version) + 1
            version = self.version
            self.acks[version] = ack = Future()
            msg = theta_message(
                theta, version, strategy=strategy, iteration=k, controller=controller
            )
            msg.header.stamp = self.get_clock().now().to_msg()
            self.theta_pub.publish(msg)
            status = await self.within(
                ack, self.episode_timeout, f"acknowledgement of theta {version}"
            )
            del self.acks[version]
            if status.level == DiagnosticStatus.OK:
                self.active_controller = controller
                return version
            if attempt == 1 and self.mpc_version >= version:
                continue  # the MPC had a newer version (this learner restarted): go above it
            raise GraphError(f"the MPC rejected theta {version} ({controller}): {status.message}")
        raise AssertionError("unreachable")

    async def publish_learned(self, record: IterationRecord) -> None:
        """After a retraining: the kept theta as the current learned one, and the status."""
        await self.publish_theta(
            record.theta, record.controller_id, self.strategy, record.iteration
        )
        self.get_logger().info(
            f"iteration {record.iteration}/{self.steps}: {record.n_labels} labels, "
            f"loss {record.loss:.4g}, evaluation settling mean "
            f"{np.mean(record.eval_settling):.2f} max {int(np.max(record.eval_settling))}"
        )
        self.publish_status(LearnerStatus.STATE_TRAINING, "retrained", record)

    async def ask(self, task) -> float:
        """The label of one pair from the labeller, stored durably before it is returned."""
        first, second = self.loop.trajectory(task.first), self.loop.trajectory(task.second)
        query_id = f"{self.strategy}/seed{self.config.sizes.seed}/pair{task.pair_id}"
        if (stored := self.stored_labels.pop(query_id, None)) is not None:
            return self.reuse_label(task, stored)
        request = Compare.Request(
            query_id=query_id,
            first=trajectory_message(first, self.episode_of[task.first]),
            second=trajectory_message(second, self.episode_of[task.second]),
        )
        for attempt in range(1, self.max_attempts + 1):
            response = await self.answer_of(request)
            if response.preferred in LABELS:
                label = LABELS[response.preferred]
                self.store_label(task, query_id, label, response)
                return label
            self.get_logger().warning(
                f"{query_id} skipped by {response.answered_by} ({response.comment!r}); "
                f"asking again {attempt}/{self.max_attempts}"
            )
        raise GraphError(f"{query_id}: no label after {self.max_attempts} tries")

    async def answer_of(self, request: Compare.Request) -> Compare.Response:
        """The labeller's response, sending the query again every `label_resend` seconds while
        unanswered (a restarted labeller lost the request it had; it answers a query it already
        answered from its store, so a resend never asks a person twice)."""
        deadline = time.monotonic() + self.label_timeout if self.label_timeout > 0 else math.inf
        while True:
            self.counts["queries"] += 1
            future = self.compare_client.call_async(request)
            wait = min(self.label_resend or math.inf, deadline - time.monotonic())
            try:
                return await self.within(future, 0.0 if math.isinf(wait) else max(wait, 1e-3),
                                         f"label of {request.query_id}")  # fmt: skip
            except GraphError:
                if time.monotonic() >= deadline:
                    raise
                self.get_logger().warning(
                    f"{request.query_id}: no answer in {self.label_resend} s; sending it again"
                )

    def reuse_label(self, task, stored: dict[str, Any]) -> float:
        """The durable label of a resumed run, if it is the same pair; GraphError if not."""
        pair = [list(task.first), list(task.second)]
        if [stored["first"], stored["second"]] != pair:
            raise GraphError(
                f"{stored['query_id']} in labels.jsonl labels {stored['first']} vs "
                f"{stored['second']}, this run asks {pair[0]} vs {pair[1]}: not the same run "
                "(resume with the same parameters)"
            )
        self.counts["reused_labels"] += 1
        return float(stored["label"])

    def store_label(self, task, query_id: str, label: float, response: Compare.Response) -> None:
        self.counts["labels"] += 1
        if self.labels is not None:
            self.labels.append(
                {
                    "query_id": query_id,
                    "pair_id": task.pair_id,
                    "first": list(task.first),
                    "second": list(task.second),
                    "label": label,
                    "answered_by": response.answered_by,
                    "comment": response.comment,
                    "latency": response.latency.sec + response.latency.nanosec * 1e-9,
                }
            )

    def summary(self) -> dict[str, Any]:
        extra = {
            "counts": dict(self.counts),
            "theta_versions": self.version,
            "wall_time": time.monotonic() - self.started,
            "parameters": {self.get_name(): self.parameter_values()},
        }
        return summary_dict(self.config, self.strategy, self.loop.history, extra)

    def publish_status(self, state: int, message: str, record: IterationRecord | None = None):
        msg = LearnerStatus(
            state=state,
            strategy=self.strategy,
            iterations=self.steps,
            n_labels=len(self.loop.labels),
            loss=float("nan"),
            theta_version=self.version,
            message=message,
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        last = record or (self.loop.history[-1] if self.loop.history else None)
        if last is not None:
            msg.iteration = last.iteration
            msg.loss = last.loss
            msg.eval_settling_times = [float(v) for v in last.eval_settling]
            msg.eval_mean_settling_time = float(np.mean(last.eval_settling))
            msg.eval_max_settling_time = float(np.max(last.eval_settling))
        self.status_pub.publish(msg)

    # ---- awaiting without blocking -----------------------------------------------------------
    async def within(self, future: Future, timeout: float, what: str):
        """Await `future`; fail with GraphError after `timeout` wall seconds (0 = no limit)."""
        if timeout <= 0:
            return await future
        entry = (time.monotonic() + timeout, future, TimedOutError(f"no {what} within {timeout} s"))
        self.add_deadline(entry)
        try:
            return await future
        finally:
            if entry in self.deadlines:
                self.deadlines.remove(entry)

    async def sleep(self, seconds: float) -> None:
        """Wait `seconds` of wall time while the executor serves everything else."""
        future = Future()
        self.add_deadline((time.monotonic() + seconds, future, None))
        await future

    def add_deadline(self, entry: tuple[float, Future, Exception | None]) -> None:
        self.deadlines.append(entry)
        self.arm_watchdog()

    def arm_watchdog(self) -> None:
        """Let the watchdog fire at the earliest deadline, or not at all when there is none."""
        if not self.deadlines:
            self.watchdog.cancel()
            return
        delay = min(deadline for deadline, _, _ in self.deadlines) - time.monotonic()
        self.watchdog.timer_period_ns = round(1e9 * max(delay, WATCHDOG_MIN_DELAY))
        self.watchdog.reset()

    def on_watchdog(self) -> None:
        """Settle the futures whose deadline passed: a sleep ends, a wait times out."""
        now = time.monotonic()
        for entry in [e for e in self.deadlines if e[0] <= now]:
            self.deadlines.remove(entry)
            _, future, error = entry
            if not future.done():
                if error is None:
                    future.set_result(None)
                else:
                    future.set_exception(error)
        self.arm_watchdog()


def main(args: list[str] | None = None) -> int:
    """Run one AL loop and exit: 0 when it finished, 1 when it stopped on an error."""
    interrupted = interrupt_once(signal.SIGINT)  # a burst of Ctrl-C raises once
    rclpy.init(args=args)
    node = None
    try:
        node = LearnerNode()
        rclpy.spin_until_future_complete(node, node.done)
        rclpy.spin_until_future_complete(node, Future(), timeout_sec=0.5)  # deliver the last
        return 0 if node.done.done() and node.done.exception() is None else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    except Exception:
        if interrupted_start(interrupted):
            return 1
        raise
    finally:
        quiet_cleanup()  # no traceback from a second Ctrl-C (ros2 launch sends one)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
