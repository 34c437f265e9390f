"""The human node: serves /prefmpc/compare like the oracle, but a person gives the answer.

Each query goes into the durable pending set (`pending.PendingStore`); the whole set goes out on
/prefmpc/pending as one PendingSet (latched, depth 1: the latest message is the current state,
also for a late subscriber), and the page shows the same snapshot. A query's Compare request is
answered when the person's answer is stored, from /prefmpc/answer, the web page or the terminal
prompt. The Compare handler is an `async def` that
awaits an rclpy Future, so the executor is never blocked and any number of queries may wait.
rclpy's EventsExecutor does not await async service handlers (ros2/rclpy#1473): this node runs
on a SingleThreadedExecutor, in its own process (`main`, as `prefmpc run --labeler human` starts
it). Web and terminal threads never touch rclpy: their answers reach the node through a queue
that a 20 ms timer drains on the executor thread.

Withdrawals: the learner owns the labels and serves /prefmpc/withdraw; the page and the terminal
withdraw through it (the node calls it for them), and the node stores a withdrawal once the
learner took it, or once /learner/progress lists it (one made elsewhere, or while this node was
down). The learner watches /prefmpc/pending instead of a timer: each PendingSet names this
node's `session` (new at every start) and marks the queries a request waits for, so a learner
whose request died with an earlier session sends it again, and only then.

What the page shows besides the query: the learner's status, /learner/progress (the published
controller's closed loop beside the best C^0's, the learner's own label-only measure, the run's
end) and the settling band of this labeller's description (`guide`), which the node also
publishes on /prefmpc/labeller.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import math
import queue
import secrets
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.service_introspection import ServiceIntrospectionState
from rclpy.task import Future

from prefmpc_common import names, qos
from prefmpc_common.durable_log import DurableLogError
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import spin_node
from prefmpc_human.frontends import InboxAnswer, InboxItem, LabelView
from prefmpc_human.guide import NO_GUIDE, human_description
from prefmpc_human.messages import (
    choice_name,
    fill_response,
    left_region_step,
    pending_set_message,
    plot_series,
    progress_state,
    trajectory_record,
)
from prefmpc_human.pending import (
    MAX_QUERY_ID,
    Answer,
    AnswerRejectedError,
    PendingStore,
    Query,
    WithdrawRejectedError,
)
from prefmpc_human.terminal import TerminalPrompt
from prefmpc_human.web import WebServer, is_loopback, new_token
from prefmpc_learner.messages import (
    MalformedMessageError,
    description_message,
    trajectory_from_message,
)
from prefmpc_learner.metrics import EPS
from prefmpc_msgs.msg import LabellerDescription, LearnerProgress, LearnerStatus, PendingSet
from prefmpc_msgs.srv import Answer as AnswerSrv
from prefmpc_msgs.srv import Compare, Withdraw
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig

INBOX_PERIOD = 0.02  # seconds between drains of the web/terminal answer queue
STATES = {
    LearnerStatus.STATE_INITIALIZING: "initializing",
    LearnerStatus.STATE_QUERYING: "querying",
    LearnerStatus.STATE_TRAINING: "training",
    LearnerStatus.STATE_EVALUATING: "evaluating",
    LearnerStatus.STATE_DONE: "done",
    LearnerStatus.STATE_ERROR: "error",
}
ANSWERED_SHOWN = 50  # most recent answers on the page
STATUS_TEXT = 500  # characters of the learner's status message shown


def _read_only(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=True)


def settle(verdict: concurrent.futures.Future) -> Callable[[tuple[bool, str]], None]:
    """Sets `verdict`'s result, unless its front end stopped waiting (it was cancelled)."""

    def reply(result: tuple[bool, str]) -> None:
        with contextlib.suppress(concurrent.futures.InvalidStateError):
            verdict.set_result(result)

    return reply


class HumanNode(GraphNode):
    """Asks a person each preference query and answers the learner once the person has."""

    def __init__(self, **kwargs) -> None:
        super().__init__("human", **kwargs)
        p = self.declare_parameter
        path = p("store", "human_queries.jsonl", _read_only("JSONL of queries and answers")).value
        self.eps = p("eps", EPS, _read_only("settling band of the guide [output units]")).value
        guide = p(
            "guide",
            "paper",
            _read_only(f"the labeller whose settling band the page draws; {NO_GUIDE!r}: none"),
        ).value
        host = p("host", "127.0.0.1", _read_only("interface of the page; keep it local")).value
        port = p("port", 8765, _read_only("port of the page; 0 = any free port")).value
        token = p(
            "token", "", _read_only("token the page requires; '' = none on loopback, else new")
        ).value
        web = p("web", True, _read_only("serve the labelling web page")).value
        terminal = p("terminal", False, _read_only("prompt on this terminal")).value
        self.budget = p("label_budget", 0, _read_only("labels the run needs; 0 = unknown")).value
        self.remind_after = p(
            "remind_after", 300.0, _read_only("log queries waiting longer [s]; 0 = never")
        ).value
        self.recording = p(
            "recording", "", _read_only("the run's recording, shown at its end ('' = none)")
        ).value
        self.plant = plant = self.declare_dataclass(PlantConfig, PLANT_SETTINGS).plant()
        self.C = np.asarray(plant.C, dtype=float)
        self.u_box = (np.asarray(plant.u_min).tolist(), np.asarray(plant.u_max).tolist())
        self.labels = {  # what the page calls each output and input: [name, unit]
            "outputs": [
                list(pair) for pair in zip(plant.output_names, plant.output_units, strict=True)
            ],
            "inputs": [
                list(pair) for pair in zip(plant.input_names, plant.input_units, strict=True)
            ],
        }
        n_steps = self.declare("n_steps", 30, "steps of an episode (the guide's runs)")
        self.description = human_description(guide, plant, self.eps, n_steps)
        self.store = PendingStore(Path(path))
        self.session = secrets.token_hex(8)  # a new one at every start: see the module docstring
        self.waiting: dict[str, list[Future]] = {}
        self.status: dict[str, Any] | None = None
        self.progress: dict[str, Any] | None = None
        self.reminded: set[str] = set()
        self.inbox: queue.SimpleQueue[InboxItem] = queue.SimpleQueue()
        self.page = LabelView()

        self.pending_pub = self.create_publisher(PendingSet, names.PENDING_TOPIC, qos.PENDING_QOS)
        self.pending_revision = 0
        self.labeller_pub = self.create_publisher(
            LabellerDescription, names.LABELLER_TOPIC, qos.LATCHED_QOS
        )
        # reentrant: a waiting Compare coroutine must not hold back the next request
        self.compare_srv = self.create_service(
            Compare, names.COMPARE_SERVICE, self.on_compare, callback_group=ReentrantCallbackGroup()
        )
        self.answer_srv = self.create_service(AnswerSrv, names.ANSWER_SERVICE, self.on_answer)
        for service in (self.compare_srv, self.answer_srv):
            service.configure_introspection(
                self.get_clock(), qos.EVENT_QOS, ServiceIntrospectionState.CONTENTS
            )
        # the learner serves (and its introspection records) the withdrawals
        self.withdraw_client = self.create_client(Withdraw, names.WITHDRAW_SERVICE)
        self.create_subscription(
            LearnerStatus, names.LEARNER_STATUS_TOPIC, self.on_status, qos.LATCHED_QOS
        )
        self.create_subscription(
            LearnerProgress, names.LEARNER_PROGRESS_TOPIC, self.on_progress, qos.LATCHED_QOS
        )
        self.create_timer(INBOX_PERIOD, self.on_inbox)
        if self.remind_after > 0:
            self.create_timer(min(self.remind_after, 60.0), self.on_remind)

        if not token and not is_loopback(host):
            token = new_token()  # beyond loopback the page is never open to all
        self.web = WebServer(self.page, self.inbox, host, port, token or None) if web else None
        self.url = self.web.start() if self.web else ""
        self.prompt = TerminalPrompt(self.page, self.inbox) if terminal else None
        if self.prompt:
            self.prompt.start()
        self.get_logger().info(
            f"{len(self.store.pending)} queries pending, {len(self.store.answered)} answered, "
            f"{len(self.store.withdrawn)} withdrawn ({path}); labelling page: {self.url or 'off'}"
        )
        description = description_message(self.description)
        description.header.stamp = self.get_clock().now().to_msg()
        self.labeller_pub.publish(description)
        self.publish_pending()

    async def on_compare(self, request: Compare.Request, response: Compare.Response):
        """Answer from the store if answered before; else wait (asynchronously) for a person."""
        try:
            if not 0 < len(request.query_id) <= MAX_QUERY_ID:
                raise MalformedMessageError(f"query_id must have 1-{MAX_QUERY_ID} characters")
            if request.query_id in self.store.withdrawn:
                again = self.store.withdrawn[request.query_id][1].requery_id or "a new id"
                raise MalformedMessageError(f"its answer was withdrawn; ask {again!r} instead")
            first = trajectory_from_message(request.first)
            second = trajectory_from_message(request.second)
            if not np.array_equal(first.x0, second.x0):
                raise MalformedMessageError("the two trajectories start from different x0")
            if {first.x.shape[1], second.x.shape[1]} != {self.C.shape[1]} or {
                first.u.shape[1],
                second.u.shape[1],
            } != {len(self.u_box[0])}:
                raise MalformedMessageError(
                    f"the plant model has nx, nu = {self.C.shape[1]}, {len(self.u_box[0])}"
                )
        except MalformedMessageError as exc:
            self.get_logger().error(f"query {request.query_id!r} refused: {exc}")
            response.preferred = Compare.Response.SKIPPED
            response.answered_by = "human"
            response.comment = f"rejected: {exc}"
            return response
        query = Query(
            request.query_id, trajectory_record(request.first), trajectory_record(request.second)
        )
        try:
            stored = self.store.add(query)
        except DurableLogError as exc:  # not stored, so not asked: the learner asks again
            self.get_logger().error(f"query {request.query_id!r} not stored: {exc}")
            response.preferred = Compare.Response.SKIPPED
            response.answered_by = "human"
            response.comment = f"not stored: {exc.strerror}"
            return response
        if stored is not None:
            self.get_logger().info(f"{query.query_id} was answered before: {stored.choice}")
            return fill_response(response, stored)
        future = Future()
        self.waiting.setdefault(query.query_id, []).append(future)
        self.get_logger().info(f"{query.query_id} waits for a person")
        self.publish_pending()
        answer: Answer = await future
        return fill_response(response, answer)

    def on_answer(self, request: AnswerSrv.Request, response: AnswerSrv.Response):
        response.accepted, response.reason = self.resolve(
            request.query_id, choice_name(request.choice), request.comment, "human:service"
        )
        return response

    def on_inbox(self) -> None:
        """Take the answers and withdrawals of the web page and the terminal (executor thread
        only)."""
        while not self.inbox.empty():
            item = self.inbox.get_nowait()
            if isinstance(item, InboxAnswer):
                item.verdict.set_result(
                    self.resolve(item.query_id, item.choice, item.comment, item.source)
                )
            else:
                self.withdraw(item.query_id, item.comment, item.source, settle(item.verdict))

    def on_status(self, msg: LearnerStatus) -> None:
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731 (the page's JSON)
        evaluated = len(msg.eval_settling_times) > 0  # none before the first evaluation
        self.status = {
            "state": STATES.get(msg.state, str(msg.state)),
            "iteration": msg.iteration,
            "iterations": msg.iterations,
            "n_labels": msg.n_labels,
            "theta_version": msg.theta_version,
            "eval_states": len(msg.eval_settling_times),
            "eval_mean": finite(msg.eval_mean_settling_time) if evaluated else None,
            "eval_max": finite(msg.eval_max_settling_time) if evaluated else None,
            "message": msg.message[:STATUS_TEXT],
        }
        self.page.publish(self.page_state())

    def on_progress(self, msg: LearnerProgress) -> None:
        """What the learner's labels bought; a withdrawal it lists that this node has not
        stored (made elsewhere, or while this node was down) is stored now."""
        try:
            for traj in (msg.published, msg.reference):
                if traj.steps:
                    trajectory_from_message(traj)
                    if traj.nx != self.C.shape[1]:
                        raise MalformedMessageError(f"nx {traj.nx}, the plant's {self.C.shape[1]}")
        except MalformedMessageError as exc:
            self.get_logger().error(f"learner progress ignored: {exc}")
            return
        self.progress = progress_state(msg, self.C)
        changed = False
        for query_id, requery in zip(msg.withdrawn, msg.requery_ids, strict=False):
            if query_id in self.store.answered:
                try:
                    self.store.withdraw(query_id, "learner", requery_id=requery)
                    changed = True
                except WithdrawRejectedError as exc:
                    self.get_logger().error(f"withdrawal of {query_id} not stored here: {exc}")
        if changed:
            self.publish_pending()
        else:
            self.page.publish(self.page_state())

    def on_remind(self) -> None:
        """Log each query once it has waited `remind_after` seconds; nothing is dropped."""
        now = time.time()
        for query in self.store.pending.values():
            waited = now - query.received
            if waited >= self.remind_after and query.query_id not in self.reminded:
                self.reminded.add(query.query_id)
                self.get_logger().info(
                    f"{query.query_id} has waited {waited:.0f} s for a person; still pending "
                    f"({self.url or 'answer with /prefmpc/answer'})"
                )

    def resolve(self, query_id: str, choice: str, comment: str, source: str) -> tuple[bool, str]:
        """Store an answer durably, then answer every Compare request waiting for it."""
        try:
            answer = self.store.answer(query_id, choice, comment, source)
        except AnswerRejectedError as exc:
            self.get_logger().warning(f"answer from {source} rejected: {exc}")
            return False, str(exc)
        for future in self.waiting.pop(query_id, []):
            future.set_result(answer)
        self.get_logger().info(f"{query_id}: {choice} ({source})")
        self.publish_pending()
        return True, ""

    def withdraw(
        self, query_id: str, comment: str, source: str, reply: Callable[[tuple[bool, str]], None]
    ) -> None:
        """Ask the learner to take back the answer to `query_id`; store the withdrawal once it
        did. `reply((accepted, reason or the id the pair is asked again as))` is called on the
        executor thread, at once for a refusal of this node's own."""
        try:
            self.store.check_withdraw(query_id)
        except WithdrawRejectedError as exc:
            reply((False, str(exc)))
            return
        if not self.withdraw_client.service_is_ready():
            reply((False, f"no learner serves {names.WITHDRAW_SERVICE}: nothing withdrawn"))
            return
        request = Withdraw.Request(query_id=query_id, comment=comment, requested_by=source)
        call = self.withdraw_client.call_async(request)

        def on_verdict(done: Future) -> None:
            result = done.result()
            if not result.accepted:
                self.get_logger().warning(f"withdrawal of {query_id} refused: {result.reason}")
                reply((False, result.reason))
                return
            if query_id in self.store.answered:  # (not stored yet from /learner/progress)
                try:
                    self.store.withdraw(query_id, source, comment, result.requery_id)
                except WithdrawRejectedError as exc:  # the learner's list brings it back later
                    self.get_logger().error(f"withdrawal of {query_id} not stored here: {exc}")
            self.get_logger().info(f"{query_id} withdrawn ({source}); asked again as "
                                   f"{result.requery_id}")  # fmt: skip
            self.publish_pending()
            reply((True, result.requery_id))

        call.add_done_callback(on_verdict)

    def publish_pending(self) -> None:
        """The whole pending set, as one message on /prefmpc/pending, and on the page."""
        self.pending_revision += 1
        waiting = {
            qid for qid, futures in self.waiting.items() if any(not f.done() for f in futures)
        }
        self.pending_pub.publish(
            pending_set_message(
                list(self.store.pending.values()),
                waiting,
                list(self.store.answered),
                self.store.skips,
                self.session,
                self.pending_revision,
                time.time(),
            )
        )
        self.page.publish(self.page_state())

    def history(self) -> list[dict[str, Any]]:
        """The answers given, newest first, each marked withdrawn or standing."""
        rows = [
            {**self.answer_row(answer), "withdrawn": False, "requery_id": ""}
            for answer in self.store.answered.values()
        ]
        rows += [
            {**self.answer_row(answer), "withdrawn": True, "requery_id": withdrawal.requery_id}
            for answer, withdrawal in self.store.withdrawn.values()
        ]
        rows.sort(key=lambda row: row["answered_at"], reverse=True)
        return rows[:ANSWERED_SHOWN]

    @staticmethod
    def answer_row(answer: Answer) -> dict[str, Any]:
        return {
            k: getattr(answer, k)
            for k in ("query_id", "choice", "comment", "answered_by", "answered_at")
        }

    def page_state(self) -> dict[str, Any]:
        """What the page and the terminal show: the oldest pending pair in full, the rest by id,
        the history, the learner's status and progress, this labeller's band."""
        queries = list(self.store.pending.values())
        current = None
        if queries:
            query = queries[0]
            current = {"query_id": query.query_id, "received": query.received}
            for side in ("first", "second"):
                record = getattr(query, side)
                current[side] = {
                    "controller": record["controller"],
                    "theta_version": record["theta_version"],
                    "left_region_step": left_region_step(record, self.plant),
                    **plot_series(record, self.C),
                }
        return {
            "current": current,
            "pending": [q.query_id for q in queries],
            "answered": self.history(),
            "last_answer": self.store.last_standing(),
            "counts": {
                "pending": len(queries),
                "answered": len(self.store.answered),
                "withdrawn": len(self.store.withdrawn),
                "skips": self.store.skips,
                "budget": self.budget,
            },
            "labeller": self.description,
            "eps": self.eps,
            **self.labels,
            "u_min": self.u_box[0],
            "u_max": self.u_box[1],
            "status": self.status,
            "progress": self.progress,
            "recording": self.recording,
        }

    def destroy_node(self) -> None:
        if self.web:
            self.web.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return spin_node(HumanNode, args)


if __name__ == "__main__":
    sys.exit(main())
