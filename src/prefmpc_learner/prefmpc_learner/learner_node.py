"""The learner node: the core's AL loop (`ALLoop`) with every trajectory made by the graph.

A trajectory is one episode: the controller's theta published as a new version on /mpc/theta
(acknowledged on /mpc/theta_status), a reset of the plant, and the plant's record of the
episode on /plant/episode, which counts only if every input came from that version (so every
trajectory is attributable to one theta; a restarted plant or MPC costs a rerun, not a wrong
trajectory). Labels come from /prefmpc/compare and are stored durably before they count, so a
run whose learner died resumes without asking a label twice.

Withdrawals (/prefmpc/withdraw): an answer of this run is taken back durably (a record in
labels.jsonl) before the reply; the loop drops the label and asks its pair again under a new
query id (`<query id>/r<n>`), refitting at the end of that label round (`ALLoop.withdraw`). A
resumed run replays the withdrawals where they were in the log, so it ends as the
uninterrupted run with the same events. /learner/progress (latched) tells the labelling page
what the labels bought: the published theta's closed loop and the best C^0's from one
evaluation state, the learner's agreement with the answers it predicted (label-only), the
withdrawn queries and, at the end, where the summary is.

Waiting for a label: a labeller that publishes its pending set (/prefmpc/pending: the human
node) is never asked again on a timer; the wait is logged once, and the query is sent again
only when that set shows the request is gone (a restarted node: a new session, or the query
held without a waiting request). A labeller that publishes none (the oracle) is asked again
every `label_resend` seconds.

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
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.service_introspection import ServiceIntrospectionState
from rclpy.task import Future, Task

from prefmpc_common import names, qos
from prefmpc_common.durable_log import DurableLog, DurableLogError
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import interrupt_once, interrupted_start, quiet_cleanup
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.config.settings import AL_SETTINGS, DEFAULT_STRATEGY, GRAPH_STRATEGIES
from prefmpc_learner.episode_record import EpisodeRecord, MalformedEpisodeError
from prefmpc_learner.jsonio import jsonable
from prefmpc_learner.loop.al_loop import FINAL_CHECK, ALLoop, WithdrawalError
from prefmpc_learner.loop.make import make_loop
from prefmpc_learner.loop.problem import split_generators
from prefmpc_learner.loop.progress import AGREEMENT, FAVOURED, AgreementCurve, favoured
from prefmpc_learner.loop.requests import IterationRecord, SimTask, SimulateRequest
from prefmpc_learner.messages import trajectory_message
from prefmpc_learner.registries import STRATEGIES
from prefmpc_learner.trajectory import Trajectory
from prefmpc_mpc.messages import theta_message
from prefmpc_mpc.theta import Theta
from prefmpc_msgs.msg import Episode, LearnerProgress, LearnerStatus, ObjectiveParams, PendingSet
from prefmpc_msgs.srv import Compare, ResetEpisode, Withdraw
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig

WATCHDOG_MIN_DELAY = 0.005  # s: the watchdog fires at the earliest deadline, at most this often
LABELS = {
    Compare.Response.PREFER_FIRST: 1.0,
    Compare.Response.PREFER_SECOND: 0.0,
    Compare.Response.TIE: 0.5,  # trained as a soft label p = 0.5 (docs/labelling.md)
}


class GraphError(RuntimeError):
    """The graph did not do what the learner needs (a refused reset, a rejected theta, ...)."""


class TimedOutError(GraphError):
    """Nothing came within the timeout (a node died and is being restarted, or is gone)."""


@dataclass
class Watch:
    """A query sent to a labeller that publishes its pending set: `lost` is set (with the
    reason) once that set shows no request of ours waits there any more."""

    lost: Future
    sent_session: str  # the labeller's session when the query was sent ("" if none seen)
    held_by: str = ""  # the session that showed a request waiting for it


def first_of(*futures: Future) -> Future:
    """A future done with the first of `futures` that is done."""
    either = Future()

    def settle(done: Future) -> None:
        if not either.done():
            either.set_result(done)

    for future in futures:
        future.add_done_callback(settle)
    return either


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
            "label_resend",
            10.0,
            text(
                "resend an unanswered query after this many s to a labeller that publishes no "
                "pending set (the oracle); 0 = never"
            ),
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
        # the run being resumed: every record (labels and withdrawals), in order, and each
        # label by query id (each used once, in order)
        self.replay = self.labels.load() if resume and self.labels else []
        self.replayed = 0  # records of `replay` applied so far
        self.stored_labels = {r["query_id"]: r for r in self.replay if "event" not in r}
        self.ledger: dict[str, int] = {}  # query id -> pair id: the labels of this run
        self.withdrawn: dict[str, str] = {}  # query id -> the id its pair is asked again as
        self.withdrawals: list[dict[str, Any]] = []  # for summary.json
        self.relabels: Counter[int] = Counter()  # pair id -> its withdrawals so far
        self.asking: set[str] = set()  # query ids sent, not answered yet
        self.agreement = AgreementCurve()
        self.watching: dict[str, Watch] = {}
        self.labeller_session = ""  # the session of the latest /prefmpc/pending
        self.showcase: dict[tuple[str, str], Trajectory] = {}
        self.learned_msg: ObjectiveParams | None = None  # the learned theta published last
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
            "episodes": 0, "reruns": 0, "ticks": 0, "labels": 0, "queries": 0, "reused_labels": 0,
            "replayed_withdrawals": 0,
        }  # fmt: skip
        self.done = Future()
        self.run_task: Task | None = None
        self.started = time.monotonic()

        self.theta_pub = self.create_publisher(ObjectiveParams, names.THETA_TOPIC, qos.LATCHED_QOS)
        self.status_pub = self.create_publisher(
            LearnerStatus, names.LEARNER_STATUS_TOPIC, qos.LATCHED_QOS
        )
        self.progress_pub = self.create_publisher(
            LearnerProgress, names.LEARNER_PROGRESS_TOPIC, qos.LATCHED_QOS
        )
        self.create_subscription(PendingSet, names.PENDING_TOPIC, self.on_pending, qos.PENDING_QOS)
        self.withdraw_srv = self.create_service(Withdraw, names.WITHDRAW_SERVICE, self.on_withdraw)
        self.withdraw_srv.configure_introspection(
            self.get_clock(), qos.EVENT_QOS, ServiceIntrospectionState.CONTENTS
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

    def on_withdraw(self, request: Withdraw.Request, response: Withdraw.Response):
        """Take back an answer of this run (stored before the reply), or say why not."""
        try:
            response.requery_id = self.withdraw(
                request.query_id, request.requested_by, request.comment
            )
            response.accepted = True
        except WithdrawalError as exc:
            self.get_logger().warning(f"withdrawal of {request.query_id!r} refused: {exc}")
            response.accepted, response.reason = False, str(exc)
        return response

    def on_pending(self, msg: PendingSet) -> None:
        """The labeller's pending set: a query we wait for that it no longer holds with a
        request waiting (it restarted) is marked lost, and sent again."""
        self.labeller_session = msg.session
        held = {q.query_id: q.waiting for q in msg.queries}
        for query_id, watch in self.watching.items():
            if watch.lost.done():
                continue
            if held.get(query_id):
                watch.held_by = msg.session
            elif query_id in held:
                watch.lost.set_result(f"the labeller (session {msg.session}) restarted")
            elif msg.session != (watch.held_by or watch.sent_session):
                watch.lost.set_result(f"the labeller restarted (session {msg.session}) without it")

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
                        self.replay_withdrawals()
                while seen < len(self.loop.history):
                    await self.publish_learned(self.loop.history[seen])
                    seen += 1
            summary = self.summary()
            if self.output is not None:
                path = self.output / "summary.json"
                path.write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
            self.publish_status(LearnerStatus.STATE_DONE, "done")
            self.publish_progress(done=True)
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

    async def run_episode(self, task: SimTask, purpose: str | None = None):
        """One trajectory of `task` through the graph, from the plant's record of the episode;
        an episode with mixed theta versions, whose record does not fit, or lost, is rerun (the
        theta published again first when the MPC may have lost it: a restarted MPC answers
        with version 0 until the latched theta reaches it)."""
        controller, state_id = task.key
        purpose = purpose or self.purpose(state_id)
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
        """After a retraining: the kept theta as the current learned one, the status and the
        progress (the reference's showcase episode first: the MPC keeps the learned theta)."""
        await self.run_showcase()
        version = await self.publish_theta(
            record.theta, record.controller_id, self.strategy, record.iteration
        )
        self.learned_msg = theta_message(
            record.theta, version, strategy=self.strategy, iteration=record.iteration,
            controller=record.controller_id,
        )  # fmt: skip
        self.publish_progress()
        if (tally := record.fit.get(FINAL_CHECK)) is not None:
            self.get_logger().info(
                f"final check: the learned MPC won {tally['learned_wins']:g} of "
                f"{tally['states']} answers against {tally['rival']}, the best of C^0 by your "
                f"answers; publishing {record.controller_id}"
            )
        self.get_logger().info(
            f"iteration {record.iteration}/{self.steps}: {record.n_labels} labels, "
            f"loss {record.loss:.4g}, evaluation settling mean "
            f"{np.mean(record.eval_settling):.2f} max {int(np.max(record.eval_settling))}"
        )
        self.publish_status(LearnerStatus.STATE_TRAINING, "retrained", record)

    def query_id(self, pair_id: int, asked: int | None = None) -> str:
        """The id of the query of `pair_id`: `<strategy>/seed<s>/pair<i>`, and `/r<n>` once
        its answer was withdrawn n times (`asked`: that n, else as many as so far)."""
        n = self.relabels[pair_id] if asked is None else asked
        base = f"{self.strategy}/seed{self.config.sizes.seed}/pair{pair_id}"
        return f"{base}/r{n}" if n else base

    async def ask(self, task) -> float:
        """The label of one pair from the labeller, stored durably before it is returned."""
        query_id = self.query_id(task.pair_id)
        predict = getattr(self.loop, "preference_probability", None)
        predicted = None if predict is None else predict(task.pair_id)
        round_k = getattr(self.loop, "rounds_opened", 0) - 1
        if (stored := self.stored_labels.pop(query_id, None)) is not None:
            label = self.reuse_label(task, stored)
        else:
            self.asking.add(query_id)
            try:
                label = await self.label_of(task, query_id, predicted)
            finally:
                self.asking.discard(query_id)
        self.ledger[query_id] = task.pair_id
        self.agreement.add(query_id, round_k, predicted, label)
        return label

    async def label_of(self, task, query_id: str, predicted: float | None) -> float:
        """The labeller's answer to `query_id`, asked again after a skip."""
        first, second = self.loop.trajectory(task.first), self.loop.trajectory(task.second)
        request = Compare.Request(
            query_id=query_id,
            first=trajectory_message(first, self.episode_of[task.first]),
            second=trajectory_message(second, self.episode_of[task.second]),
        )
        for attempt in range(1, self.max_attempts + 1):
            response = await self.answer_of(request)
            if response.preferred in LABELS:
                label = LABELS[response.preferred]
                self.store_label(task, query_id, label, response, predicted)
                return label
            self.get_logger().warning(
                f"{query_id} skipped by {response.answered_by} ({response.comment!r}); "
                f"asking again {attempt}/{self.max_attempts}"
            )
        raise GraphError(f"{query_id}: no label after {self.max_attempts} tries")

    async def answer_of(self, request: Compare.Request) -> Compare.Response:
        """The labeller's response. A labeller that publishes its pending set gets the query
        again only when that set shows the request gone (`watched_answer`); any other, every
        `label_resend` seconds while unanswered (a restarted labeller lost the request it had;
        it answers a query it already answered from its store, so a resend never asks a person
        twice)."""
        deadline = time.monotonic() + self.label_timeout if self.label_timeout > 0 else math.inf
        if self.count_publishers(names.PENDING_TOPIC) > 0:
            return await self.watched_answer(request, deadline)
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

    async def watched_answer(self, request: Compare.Request, deadline: float) -> Compare.Response:
        """The response of a labeller that publishes its pending set: the wait is logged once;
        the query is sent again only when `on_pending` marks it lost."""
        query_id = request.query_id
        self.get_logger().info(
            f"{query_id} waits for the labeller (it reports its pending queries: sent again "
            "only if it loses this one)"
        )
        while True:
            self.counts["queries"] += 1
            answered = self.compare_client.call_async(request)
            watch = self.watching[query_id] = Watch(Future(), self.labeller_session)
            wait = deadline - time.monotonic()
            try:
                await self.within(first_of(answered, watch.lost), 0.0 if math.isinf(wait)
                                  else max(wait, 1e-3), f"label of {query_id}")  # fmt: skip
            finally:
                del self.watching[query_id]
            if answered.done():
                return answered.result()
            self.get_logger().info(f"{query_id}: {watch.lost.result()}; sending it again")

    def withdraw_refusal(self, query_id: str) -> str | None:
        """Why the answer to `query_id` cannot be taken back now, or None if it can."""
        if query_id in self.withdrawn:
            return f"already withdrawn: {query_id!r} (asked again as {self.withdrawn[query_id]!r})"
        if query_id in self.asking:
            return f"not answered yet: {query_id!r} is being asked"
        if query_id not in self.ledger:
            where = f" in {self.output}" if self.output else ""
            return (
                f"unknown query id {query_id!r}: not a label of this run ({self.strategy}, "
                f"seed {self.config.sizes.seed}{where}); an earlier run's cannot be withdrawn"
            )
        if not hasattr(self.loop, "withdraw_refusal"):
            return f"the {self.strategy} loop cannot take a label back"
        return self.loop.withdraw_refusal(self.ledger[query_id])

    def withdraw(
        self, query_id: str, requested_by: str, comment: str, replayed: bool = False
    ) -> str:
        """Take back the answer to `query_id`: stored (unless `replayed` from the log), then
        dropped from the loop, whose pair is asked again; returns the new query id.
        WithdrawalError says why not."""
        if (reason := self.withdraw_refusal(query_id)) is not None:
            raise WithdrawalError(reason)
        pair_id = self.ledger[query_id]
        requery = self.query_id(pair_id, self.relabels[pair_id] + 1)
        record = {
            "event": "withdraw",
            "query_id": query_id,
            "pair_id": pair_id,
            "requery_id": requery,
            "requested_by": requested_by,
            "comment": comment,
        }
        if self.labels is not None and not replayed:
            try:
                self.labels.append(record)
            except DurableLogError as exc:
                raise WithdrawalError(f"not stored ({exc.strerror}): nothing withdrawn") from exc
        round_k = self.loop.withdraw(pair_id)
        self.relabels[pair_id] += 1
        self.withdrawn[query_id] = requery
        del self.ledger[query_id]
        self.agreement.withdraw(query_id)
        self.withdrawals.append({**record, "round": round_k})
        self.get_logger().info(
            f"{query_id} withdrawn ({requested_by}); its pair is asked again as {requery} "
            f"in label round {round_k}, and fitted at that round's end"
        )
        self.publish_progress()
        return requery

    def replay_withdrawals(self) -> None:
        """Resuming: apply each stored withdrawal as soon as every label before it in the log
        has been used (where the uninterrupted run had it)."""
        while self.replayed < len(self.replay):
            record = self.replay[self.replayed]
            if "event" not in record and record["query_id"] in self.stored_labels:
                return  # a label not used yet
            if record.get("event") == "withdraw":
                try:
                    requery = self.withdraw(
                        record["query_id"], record["requested_by"], record["comment"], True
                    )
                except WithdrawalError as exc:
                    raise GraphError(
                        f"labels.jsonl withdraws {record['query_id']}, which this run cannot "
                        f"({exc}): not the same run (resume with the same parameters)"
                    ) from exc
                if requery != record["requery_id"]:
                    raise GraphError(f"labels.jsonl asks again as {record['requery_id']}, this "
                                     f"run as {requery}: not the same run")  # fmt: skip
                self.counts["replayed_withdrawals"] += 1
            self.replayed += 1

    async def run_showcase(self) -> None:
        """The best C^0's closed loop from the showcase state, once per member it picks."""
        state, best = self.showcase_state(), self.favoured()
        problem = self.loop.problem
        if state is None or best is None or (best, state) in self.showcase:
            return
        task = SimTask((best, state), problem.controllers[best], problem.states[state], -1,
                       self.config.sizes.n_steps)  # fmt: skip
        self.showcase[(best, state)] = await self.run_episode(task, purpose=f"showcase {best}")

    def showcase_state(self) -> str | None:
        """The fixed state of the page's closed loops: the first evaluation state."""
        states = self.loop.problem.eval_states
        return states[0] if states else None

    def favoured(self) -> str | None:
        """The C^0 member the labels favour (`progress.favoured`)."""
        return favoured(self.loop.pairs, self.loop.labels, self.loop.problem.controllers)

    def publish_progress(self, done: bool = False) -> None:
        """/learner/progress: what the labels bought so far (see the module docstring)."""
        state, best = self.showcase_state(), self.favoured()
        history = self.loop.history
        ks, values, counts = self.agreement.points(history[-1].iteration if history else 0)
        msg = LearnerProgress(
            strategy=self.strategy, showcase_state=state or "", reference_rule=FAVOURED,
            measure=AGREEMENT[0], measure_caption=AGREEMENT[1], measure_iterations=ks,
            measure_values=values, measure_counts=counts, withdrawn=list(self.withdrawn),
            requery_ids=list(self.withdrawn.values()),
            done=done,
            summary_path=str(self.output / "summary.json") if done and self.output else "",
        )  # fmt: skip
        msg.header.stamp = self.get_clock().now().to_msg()
        if self.learned_msg is not None:
            msg.theta = self.learned_msg
            key = (self.learned_msg.controller, state or "")
            if key in self.episode_of:
                msg.published = trajectory_message(self.loop.trajectory(key), self.episode_of[key])
        if state is not None and best is not None and (best, state) in self.showcase:
            key = (best, state)
            msg.reference = trajectory_message(self.showcase[key], self.episode_of[key])
        self.progress_pub.publish(msg)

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

    def store_label(
        self,
        task,
        query_id: str,
        label: float,
        response: Compare.Response,
        predicted: float | None,
    ) -> None:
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
                    "predicted": predicted,  # the learner's probability of "first", before
                }
            )

    def summary(self) -> dict[str, Any]:
        extra = {
            "counts": dict(self.counts),
            "withdrawals": list(self.withdrawals),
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
            eval_mean_settling_time=float("nan"),  # no evaluation yet
            eval_max_settling_time=float("nan"),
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
