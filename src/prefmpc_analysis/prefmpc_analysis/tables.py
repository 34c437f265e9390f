"""The learning run rebuilt from a recording as pandas tables: `load(bag)` for notebooks.

Example::

    from prefmpc_analysis import load

    run = load("out/run/bag")
    run.iterations[["iteration", "eval_mean_settling", "eval_max_settling"]]
    run.queries.groupby("answered_by").latency.describe()
    run.ticks[run.ticks.episode_id == 5][["step", "y", "u"]]

Only topic names and the fields below are used, so any recording of the graph in the ROS 2 MCAP
profile reads the same. Times are the recorder's log times, ns since the epoch.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from prefmpc_analysis.recording import RawMessage, Recording, read
from prefmpc_common.names import (
    COMPARE_SERVICE,
    CONTROL_TOPIC,
    LEARNER_STATUS_TOPIC,
    RESET_SERVICE,
    STATE_TOPIC,
    THETA_TOPIC,
    service_events,
)
from prefmpc_learner.metrics import max_abs_u, settling_time

RESET_EVENTS = service_events(RESET_SERVICE)
COMPARE_EVENTS = service_events(COMPARE_SERVICE)

# topic -> (ROS type, fields the tables read); checked against the bag's own definitions
NEEDED: dict[str, list[tuple[str, tuple[str, ...]]]] = {
    STATE_TOPIC: [("prefmpc_msgs/msg/PlantState", ("episode_id", "step", "horizon", "x", "y"))],
    CONTROL_TOPIC: [
        ("prefmpc_msgs/msg/Control", ("episode_id", "step", "u", "theta_version", "solve_time"))
    ],
    THETA_TOPIC: [
        (
            "prefmpc_msgs/msg/ObjectiveParams",
            ("version", "nx", "nu", "q", "r", "p", "strategy", "iteration", "controller"),
        )
    ],
    LEARNER_STATUS_TOPIC: [
        (
            "prefmpc_msgs/msg/LearnerStatus",
            ("state", "strategy", "iteration", "n_labels", "loss", "theta_version", "message"),
        )
    ],
    RESET_EVENTS: [
        ("prefmpc_msgs/srv/ResetEpisode_Event", ("info", "request", "response")),
        ("prefmpc_msgs/srv/ResetEpisode_Request", ("episode_id", "x0", "horizon", "purpose")),
    ],
    COMPARE_EVENTS: [
        ("prefmpc_msgs/srv/Compare_Event", ("info", "request", "response")),
        ("prefmpc_msgs/srv/Compare_Request", ("query_id", "first", "second")),
        ("prefmpc_msgs/srv/Compare_Response", ("preferred", "answered_by", "comment", "latency")),
        ("prefmpc_msgs/msg/Trajectory", ("nx", "nu", "steps", "x", "u", "x0", "controller")),
    ],
}
# Compare.Response.preferred -> the label the learner trains on (SKIPPED has none)
LABELS = {0: 1.0, 1: 0.0, 2: 0.5}
# service_msgs/ServiceEventInfo.event_type: the server's events first, the client's as fallback
REQUEST_EVENTS = (1, 0)  # REQUEST_RECEIVED, REQUEST_SENT
RESPONSE_EVENTS = (2, 3)  # RESPONSE_SENT, RESPONSE_RECEIVED


@dataclass
class Tables:
    """One learning run: every query, episode, theta version, tick, status and AL iteration."""

    path: str
    truncated: bool
    queries: pd.DataFrame
    episodes: pd.DataFrame
    thetas: pd.DataFrame
    ticks: pd.DataFrame
    statuses: pd.DataFrame
    iterations: pd.DataFrame


def natural_key(text: str) -> tuple:
    """ "e2" before "e10": evaluation states in the learner's order."""
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", text))


def _messages(rec: Recording, topic: str) -> Iterator[tuple[RawMessage, Any]]:
    if topic not in rec.topics:
        return
    for typename, fields in NEEDED[topic]:
        rec.require(topic, typename, fields)
    for message in rec.messages:
        if message.topic == topic:
            yield message, rec.decode(message)


def _service_calls(rec: Recording, topic: str) -> list[tuple[int, Any, int | None, Any]]:
    """(request time, request, response time, response) per call, in request order.

    A call is keyed by the client's gid and sequence number; a bag may hold both sides' events
    (`ros2 bag record` of client and server introspection), so one side is kept per call.
    """
    requests: dict[tuple, tuple[int, int, Any]] = {}
    responses: dict[tuple, tuple[int, int, Any]] = {}
    for message, event in _messages(rec, topic):
        key = (bytes(np.asarray(event.info.client_gid, dtype=np.uint8)), event.info.sequence_number)
        kind = event.info.event_type
        for events, payload, store in (
            (REQUEST_EVENTS, event.request, requests),
            (RESPONSE_EVENTS, event.response, responses),
        ):
            if kind in events and payload:
                rank = events.index(kind)
                if key not in store or rank < store[key][0]:
                    store[key] = (rank, message.log_time, payload[0])
    calls = []
    for key, (_, t_req, request) in sorted(requests.items(), key=lambda kv: kv[1][1]):
        _, t_resp, response = responses.get(key, (0, None, None))
        calls.append((t_req, request, t_resp, response))
    return calls


def _ticks(rec: Recording) -> pd.DataFrame:
    rows: dict[tuple[int, int], dict[str, Any]] = {}
    for message, msg in _messages(rec, STATE_TOPIC):
        row = rows.setdefault((msg.episode_id, msg.step), {})
        row.update(time=message.log_time, horizon=msg.horizon, x=msg.x, y=msg.y)
    for message, msg in _messages(rec, CONTROL_TOPIC):
        row = rows.setdefault((msg.episode_id, msg.step), {})
        row.update(
            control_time=message.log_time,
            u=msg.u,
            theta_version=msg.theta_version,
            solve_time=msg.solve_time,
        )
    columns = ["time", "horizon", "x", "y", "control_time", "u", "theta_version", "solve_time"]
    frame = pd.DataFrame(
        [{"episode_id": e, "step": s, **row} for (e, s), row in sorted(rows.items())],
        columns=["episode_id", "step", *columns],
    )
    return frame.astype({"theta_version": "Int64", "time": "Int64", "control_time": "Int64"})


def _episode_row(request: Any, t_req: int, response: Any, ticks: pd.DataFrame | None) -> dict:
    kind, controller, state_id = ([*request.purpose.split(maxsplit=2), "", ""])[:3]
    row = {
        "episode_id": request.episode_id,
        "time": t_req,
        "kind": kind,
        "controller": controller,
        "state_id": state_id,
        "x0": request.x0,
        "horizon": request.horizon,
        "accepted": None if response is None else bool(response.accepted),
        "theta_versions": (),
        "complete": False,
        "settling_time": np.nan,
        "max_u": np.nan,
    }
    if ticks is None:
        return row
    states = ticks[ticks.time.notna()]
    controls = ticks[ticks.control_time.notna()]
    horizon = request.horizon or (int(states.horizon.iloc[0]) if len(states) else 0)
    row["horizon"] = horizon
    row["theta_versions"] = tuple(sorted(set(controls.theta_version.astype(int))))
    row["complete"] = horizon > 0 and len(states) == horizon + 1 and len(controls) == horizon
    if row["complete"]:
        row["settling_time"] = settling_time(np.stack(states.y.to_numpy()))
        row["max_u"] = max_abs_u(np.stack(controls.u.to_numpy()))
    return row


def _episodes(rec: Recording, ticks: pd.DataFrame) -> pd.DataFrame:
    by_episode = dict(iter(ticks.groupby("episode_id")))
    rows = [
        _episode_row(request, t_req, response, by_episode.get(request.episode_id))
        for t_req, request, _, response in _service_calls(rec, RESET_EVENTS)
    ]
    if not rows:
        columns = ["episode_id", "kind", "controller", "state_id", "complete", "mixed"]
        return pd.DataFrame(columns=columns)
    frame = pd.DataFrame(rows)
    frame["mixed"] = frame.theta_versions.map(len) > 1
    return frame


def _trajectory(prefix: str, traj: Any) -> dict[str, Any]:
    return {
        f"{prefix}_controller": traj.controller,
        f"{prefix}_theta_version": traj.theta_version,
        f"{prefix}_x": np.asarray(traj.x).reshape(traj.steps + 1, traj.nx),
        f"{prefix}_u": np.asarray(traj.u).reshape(traj.steps, traj.nu),
    }


def _queries(rec: Recording) -> pd.DataFrame:
    rows = []
    for t_req, request, t_resp, response in _service_calls(rec, COMPARE_EVENTS):
        row = {
            "query_id": request.query_id,
            "time": t_req,
            "x0": np.asarray(request.first.x0),
            **_trajectory("first", request.first),
            **_trajectory("second", request.second),
            "answer_time": t_resp,
            "answered": response is not None,
            "preferred": None if response is None else int(response.preferred),
            "label": np.nan if response is None else LABELS.get(response.preferred, np.nan),
            "answered_by": None if response is None else response.answered_by,
            "comment": None if response is None else response.comment,
            "latency": np.nan
            if response is None
            else response.latency.sec + response.latency.nanosec * 1e-9,
        }
        rows.append(row)
    return (
        pd.DataFrame(rows).astype({"answer_time": "Int64"})
        if rows
        else pd.DataFrame(columns=["query_id", "time", "answered", "label", "answer_time"])
    )


def theta_kind(strategy: str) -> str:
    """ "c0" (a C^0 member), "candidate" (under evaluation) or "kept" (an AL iteration's theta)."""
    if strategy == "c0":
        return "c0"
    return "candidate" if strategy.endswith(":candidate") else "kept"


def _thetas(rec: Recording, ticks: pd.DataFrame) -> pd.DataFrame:
    controls = ticks[ticks.control_time.notna()].sort_values("control_time")
    first = controls.drop_duplicates("theta_version").set_index("theta_version")
    rows = []
    for message, msg in _messages(rec, THETA_TOPIC):
        used = first.loc[msg.version] if msg.version in first.index else None
        rows.append(
            {
                "version": msg.version,
                "time": message.log_time,
                "strategy": msg.strategy,
                "kind": theta_kind(msg.strategy),
                "iteration": msg.iteration,
                "controller": msg.controller,
                "Q": np.asarray(msg.q).reshape(msg.nx, msg.nx),
                "R": np.asarray(msg.r).reshape(msg.nu, msg.nu),
                "P": np.asarray(msg.p).reshape(msg.nx, msg.nx),
                "first_used": None if used is None else int(used.control_time),
                "first_used_episode": None if used is None else int(used.episode_id),
            }
        )
    columns = ["version", "time", "strategy", "kind", "iteration", "controller", "first_used"]
    if not rows:
        return pd.DataFrame(columns=columns)
    frame = pd.DataFrame(rows).drop_duplicates("version")
    return frame.astype({"first_used": "Int64", "first_used_episode": "Int64"})


def _statuses(rec: Recording) -> pd.DataFrame:
    rows = [
        {
            "time": message.log_time,
            "state": msg.state,
            "strategy": msg.strategy,
            "iteration": msg.iteration,
            "iterations": msg.iterations,
            "n_labels": msg.n_labels,
            "loss": msg.loss,
            "theta_version": msg.theta_version,
            "message": msg.message,
        }
        for message, msg in _messages(rec, LEARNER_STATUS_TOPIC)
    ]
    columns = ["time", "state", "strategy", "iteration", "n_labels", "loss", "message"]
    return pd.DataFrame(rows, columns=[*columns, "iterations", "theta_version"])


def _iterations(tables: Tables) -> pd.DataFrame:
    """One row per kept theta: its evaluation settling times recomputed from the trajectories.

    The evaluation episodes of the kept controller (`evaluation <controller> e<i>`, complete,
    one theta version) ran before the kept theta was published. Loss and label count come from
    the matching "retrained" status; when it is not in the bag, n_labels counts the labels
    answered before the kept theta and loss is NaN.
    """
    episodes, statuses = tables.episodes, tables.statuses
    retrained = statuses[statuses.message == "retrained"].drop_duplicates("iteration", keep="last")
    retrained = retrained.set_index("iteration")
    labelled = tables.queries[tables.queries.label.notna()] if len(tables.queries) else None
    rows = []
    for theta in tables.thetas[tables.thetas.kind == "kept"].itertuples():
        evaluation = episodes[
            (episodes.kind == "evaluation")
            & (episodes.controller == theta.controller)
            & episodes.complete
            & ~episodes.mixed
        ].drop_duplicates("state_id", keep="last")
        evaluation = evaluation.sort_values("state_id", key=lambda s: s.map(natural_key))
        status = retrained.loc[theta.iteration] if theta.iteration in retrained.index else None
        counted = 0 if labelled is None else int((labelled.answer_time <= theta.time).sum())
        settling = evaluation.settling_time.astype(int).tolist()
        rows.append(
            {
                "iteration": theta.iteration,
                "theta_version": theta.version,
                "controller": theta.controller,
                "time": theta.time,
                "first_used": theta.first_used,
                "n_labels": counted if status is None else int(status.n_labels),
                "loss": np.nan if status is None else float(status.loss),
                "eval_states": evaluation.state_id.tolist(),
                "eval_settling": settling,
                "eval_max_u": evaluation.max_u.tolist(),
                "eval_mean_settling": float(np.mean(settling)) if settling else np.nan,
                "eval_min_settling": min(settling, default=np.nan),
                "eval_max_settling": max(settling, default=np.nan),
            }
        )
    if not rows:
        return pd.DataFrame(columns=["iteration", "theta_version", "controller", "n_labels"])
    return pd.DataFrame(rows)


def from_recording(rec: Recording) -> Tables:
    """The tables of an already read recording."""
    ticks = _ticks(rec)
    tables = Tables(
        path=str(rec.path),
        truncated=rec.truncated,
        queries=_queries(rec),
        episodes=_episodes(rec, ticks),
        thetas=_thetas(rec, ticks),
        ticks=ticks,
        statuses=_statuses(rec),
        iterations=pd.DataFrame(),
    )
    tables.iterations = _iterations(tables)
    return tables


def load(bag: str | os.PathLike[str]) -> Tables:
    """Read a recording (rosbag2 folder or .mcap, complete or truncated) into tables."""
    return from_recording(read(bag))
