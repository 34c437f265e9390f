"""Conversion between prefmpc_msgs messages and the human node's plain records (one place)."""

from __future__ import annotations

from typing import Any

import numpy as np

from prefmpc_common.messages import duration_message, time_message
from prefmpc_human.pending import CHOICES, Answer, Query
from prefmpc_msgs.msg import LearnerProgress, ObjectiveParams, PendingQuery, PendingSet
from prefmpc_msgs.msg import Trajectory as TrajectoryMsg
from prefmpc_msgs.srv import Compare
from prefmpc_plant.nonlinear import left_region

PREFERRED = {
    "first": Compare.Response.PREFER_FIRST,
    "second": Compare.Response.PREFER_SECOND,
    "tie": Compare.Response.TIE,
    "skip": Compare.Response.SKIPPED,
}
_FIELDS = ("nx", "nu", "steps", "x", "u", "x0", "controller", "theta_version", "episode_id")


def trajectory_record(msg: TrajectoryMsg) -> dict[str, Any]:
    """A Trajectory message as a JSON-ready dict (float64[] arrays become lists)."""
    return {
        name: list(value) if name in ("x", "u", "x0") else value
        for name in _FIELDS
        for value in (getattr(msg, name),)
    }


def trajectory_from_record(record: dict[str, Any]) -> TrajectoryMsg:
    """The Trajectory message a stored record holds."""
    return TrajectoryMsg(**{name: record[name] for name in _FIELDS})


def pending_message(query: Query, pending: int, answered: int, waiting: bool) -> PendingQuery:
    """One query of the pending set, with the set's counts; `waiting`: a request of this
    session waits for its answer."""
    msg = PendingQuery(
        query_id=query.query_id,
        first=trajectory_from_record(query.first),
        second=trajectory_from_record(query.second),
        pending_count=pending,
        answered_count=answered,
        waiting=waiting,
    )
    msg.header.stamp = time_message(query.received)
    return msg


def pending_set_message(
    queries: list[Query],
    waiting: set[str],
    answered_ids: list[str],
    skips: int,
    session: str,
    revision: int,
    stamp: float,
) -> PendingSet:
    """The /prefmpc/pending message: every pending query (oldest first), which of them a
    request waits for (`waiting`), the standing answers' ids, and the counts."""
    answered = len(answered_ids)
    msg = PendingSet(
        revision=revision,
        session=session,
        queries=[
            pending_message(query, len(queries), answered, query.query_id in waiting)
            for query in queries
        ],
        pending_count=len(queries),
        answered_count=answered,
        skip_count=skips,
        answered_ids=answered_ids,
    )
    msg.header.stamp = time_message(stamp)
    return msg


def fill_response(response: Compare.Response, answer: Answer) -> Compare.Response:
    """A Compare response carrying a person's answer."""
    response.preferred = PREFERRED[answer.choice]
    response.answered_by = answer.answered_by
    response.comment = answer.comment
    response.latency = duration_message(answer.latency)
    return response


def choice_name(choice: int) -> str:
    """The store's name of an Answer.srv choice constant; an unknown number stays visible."""
    return CHOICES[choice] if 0 <= choice < len(CHOICES) else str(choice)


def left_region_step(record: dict[str, Any], plant: Any) -> int | None:
    """The step at which the run left the plant's recoverable region (a fallen pole), or None."""
    x = np.asarray(record["x"], dtype=float).reshape(record["steps"] + 1, record["nx"])
    return left_region(plant, x)


def plot_series(record: dict[str, Any], C: np.ndarray) -> dict[str, list]:
    """Outputs y = C x (one list per output), their norm ||y||_2 and inputs u (one list per
    input) over steps."""
    steps, nx, nu = record["steps"], record["nx"], record["nu"]
    x = np.asarray(record["x"], dtype=float).reshape(steps + 1, nx)
    u = np.asarray(record["u"], dtype=float).reshape(steps, nu)
    y = x @ C.T
    return {"y": y.T.tolist(), "norm": np.linalg.norm(y, axis=1).tolist(), "u": u.T.tolist()}


def theta_diagonals(msg: ObjectiveParams) -> dict[str, list[float]]:
    """The diagonals of Q, R and P of a theta message (the page shows these)."""
    nx, nu = int(msg.nx), int(msg.nu)
    return {
        name: np.asarray(values, dtype=float).reshape(n, n).diagonal().tolist()
        for name, values, n in (("Q", msg.q, nx), ("R", msg.r, nu), ("P", msg.p, nx))
    }


def progress_state(msg: LearnerProgress, C: np.ndarray) -> dict[str, Any]:
    """What the page shows of /learner/progress: the published theta, both closed loops from
    the showcase state, the learner's label-only measure per iteration, the run's end."""

    def loop(traj: TrajectoryMsg) -> dict[str, Any] | None:
        if traj.steps == 0:
            return None
        record = trajectory_record(traj)
        return {"controller": traj.controller, **plot_series(record, C)}

    theta = msg.theta
    well_formed = len(theta.q) == theta.nx**2 and len(theta.r) == theta.nu**2
    published = None
    if theta.version > 0 and well_formed and len(theta.p) == theta.nx**2:
        published = {
            "version": theta.version,
            "iteration": theta.iteration,
            "controller": theta.controller,
            **theta_diagonals(theta),
        }
    return {
        "strategy": msg.strategy,
        "theta": published,
        "showcase_state": msg.showcase_state,
        "published": loop(msg.published),
        "reference": loop(msg.reference),
        "reference_rule": msg.reference_rule,
        "measure": {
            "name": msg.measure,
            "caption": msg.measure_caption,
            "iterations": list(msg.measure_iterations),
            "values": [float(v) for v in msg.measure_values],
            "counts": list(msg.measure_counts),
        },
        "withdrawn": list(msg.withdrawn),
        "done": msg.done,
        "summary_path": msg.summary_path,
    }
