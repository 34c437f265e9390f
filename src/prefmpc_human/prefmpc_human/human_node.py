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
"""

from __future__ import annotations

import math
import queue
import sys
import time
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
from prefmpc_human.frontends import InboxAnswer, LabelView
from prefmpc_human.messages import (
    choice_name,
    fill_response,
    left_region_step,
    pending_set_message,
    plot_series,
    trajectory_record,
)
from prefmpc_human.pending import (
    MAX_QUERY_ID,
    Answer,
    AnswerRejectedError,
    PendingStore,
    Query,
)
from prefmpc_human.terminal import TerminalPrompt
from prefmpc_human.web import WebServer, is_loopback, new_token
from prefmpc_learner.messages import MalformedMessageError, trajectory_from_message
from prefmpc_learner.metrics import EPS
from prefmpc_msgs.msg import LearnerStatus, PendingSet
from prefmpc_msgs.srv import Answer as AnswerSrv
from prefmpc_msgs.srv import Compare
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


class HumanNode(GraphNode):
    """Asks a person each preference query and answers the learner once the person has."""

    def __init__(self, **kwargs) -> None:
        super().__init__("human", **kwargs)
        p = self.declare_parameter
        path = p("store", "human_queries.jsonl", _read_only("JSONL of queries and answers")).value
        self.eps = p("eps", EPS, _read_only("settling band shown on the page")).value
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
        self.store = PendingStore(Path(path))
        self.waiting: dict[str, list[Future]] = {}
        self.status: dict[str, Any] | None = None
        self.reminded: set[str] = set()
        self.inbox: queue.SimpleQueue[InboxAnswer] = queue.SimpleQueue()
        self.page = LabelView()

        self.pending_pub = self.create_publisher(PendingSet, names.PENDING_TOPIC, qos.PENDING_QOS)
        self.pending_revision = 0
        # reentrant: a waiting Compare coroutine must not hold back the next request
        self.compare_srv = self.create_service(
            Compare, names.COMPARE_SERVICE, self.on_compare, callback_group=ReentrantCallbackGroup()
        )
        self.answer_srv = self.create_service(AnswerSrv, names.ANSWER_SERVICE, self.on_answer)
        for service in (self.compare_srv, self.answer_srv):
            service.configure_introspection(
                self.get_clock(), qos.EVENT_QOS, ServiceIntrospectionState.CONTENTS
            )
        self.create_subscription(
            LearnerStatus, names.LEARNER_STATUS_TOPIC, self.on_status, qos.LATCHED_QOS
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
            f"{len(self.store.pending)} queries pending, {len(self.store.answered)} answered "
            f"({path}); labelling page: {self.url or 'off'}"
        )
        self.publish_pending()

    async def on_compare(self, request: Compare.Request, response: Compare.Response):
        """Answer from the store if answered before; else wait (asynchronously) for a person."""
        try:
            if not 0 < len(request.query_id) <= MAX_QUERY_ID:
                raise MalformedMessageError(f"query_id must have 1-{MAX_QUERY_ID} characters")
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
        """Take the answers of the web page and the terminal (executor thread only)."""
        while not self.inbox.empty():
            item = self.inbox.get_nowait()
            item.verdict.set_result(
                self.resolve(item.query_id, item.choice, item.comment, item.source)
            )

    def on_status(self, msg: LearnerStatus) -> None:
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731 (the page's JSON)
        self.status = {
            "state": STATES.get(msg.state, str(msg.state)),
            "iteration": msg.iteration,
            "iterations": msg.iterations,
            "n_labels": msg.n_labels,
            "theta_version": msg.theta_version,
            "eval_mean": finite(msg.eval_mean_settling_time),
            "eval_max": finite(msg.eval_max_settling_time),
            "message": msg.message[:STATUS_TEXT],
        }
        self.page.publish(self.page_state())

    def on_remind(self) -> None:
        """Log each query once it has waited `remind_after` seconds; nothing is dropped."""
        now = time.time()
        for query in self.store.pending.values():
            waited = now - query.received
            if waited >= self.remind_after and query.query_id not in self.reminded:
                self.reminded.add(query.query_id)
                self.get_logger().warning(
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

    def publish_pending(self) -> None:
        """The whole pending set, as one message on /prefmpc/pending, and on the page."""
        self.pending_revision += 1
        self.pending_pub.publish(
            pending_set_message(
                list(self.store.pending.values()),
                len(self.store.answered),
                self.store.skips,
                self.pending_revision,
                time.time(),
            )
        )
        self.page.publish(self.page_state())

    def page_state(self) -> dict[str, Any]:
        """What the page and the terminal show: the oldest pending pair in full, the rest by id."""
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
        answered = list(self.store.answered.values())[-ANSWERED_SHOWN:][::-1]
        return {
            "current": current,
            "pending": [q.query_id for q in queries],
            "answered": [
                {k: getattr(a, k) for k in ("query_id", "choice", "comment", "answered_by")}
                for a in answered
            ],
            "counts": {
                "pending": len(queries),
                "answered": len(self.store.answered),
                "skips": self.store.skips,
                "budget": self.budget,
            },
            "eps": self.eps,
            **self.labels,
            "u_min": self.u_box[0],
            "u_max": self.u_box[1],
            "status": self.status,
        }

    def destroy_node(self) -> None:
        if self.web:
            self.web.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return spin_node(HumanNode, args)


if __name__ == "__main__":
    sys.exit(main())
