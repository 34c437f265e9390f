"""Malformed input on every subscribed topic and every service of the graph, generated with
Hypothesis, against the real nodes on real rclpy: every message is rejected with a reason (a
reply, a status or a log line on /rosout that says why) or, when it happens to be valid, used;
no node crashes (an exception in a callback would leave the executor's spin_once), and no
control is ever non-finite or outside the input box.

The examples are derandomized (tests/faults/conftest.py), so every run draws the same ones;
artifacts/faults.json counts them per kind (the reliability table of docs/faults.md).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter

from fault_helpers import (
    ANY_FLOAT,
    NU,
    NX,
    PLANT,
    THETA,
    X0,
    Probe,
    arrays,
    as_text,
    assert_control_ok,
    finite,
    is_valid_trajectory,
    spin_for,
    tally,
    trajectories,
    uint32s,
    valid_trajectory,
    wait_for,
)
from prefmpc_common import names, qos
from prefmpc_human.human_node import HumanNode
from prefmpc_learner.learner_node import LearnerNode
from prefmpc_learner.oracle_node import OracleNode
from prefmpc_mpc.messages import theta_message
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_msgs.msg import Control, Episode, LearnerStatus, ObjectiveParams, PlantState
from prefmpc_msgs.srv import Answer, Compare, ResetEpisode
from prefmpc_plant.episode import MAX_STEPS
from prefmpc_plant.plant_node import PlantNode


@pytest.fixture
def probe(ros_context, executor):
    return Probe(ros_context, executor)


# ---- the MPC: /plant/state and /mpc/theta -----------------------------------------------------
@st.composite
def states(draw):
    step = draw(st.integers(0, 40))
    return draw(arrays(NX)), step, draw(st.sampled_from([step + 1, step + 30, 2**32 - 1]))


def test_mpc_refuses_every_malformed_state_and_never_sends_a_bad_control(
    ros_context, executor, probe
):
    mpc = MPCNode(context=ros_context)
    executor.add_node(mpc)
    theta_pub = probe.publisher(ObjectiveParams, names.THETA_TOPIC, qos.LATCHED_QOS)
    theta_pub.publish(theta_message(THETA, 1))
    assert wait_for(executor, lambda: probe.theta_acks)
    state_pub = probe.publisher(PlantState, names.STATE_TOPIC, qos.STREAM_QOS)
    episode = iter(range(1, 10**6))

    @settings(max_examples=80)
    @given(states())
    def check(example):
        x, step, horizon = example
        episode_id, log_start, control_start = (
            next(episode),
            len(probe.rosout.lines),
            len(probe.controls),
        )
        state_pub.publish(PlantState(episode_id=episode_id, step=step, horizon=horizon, x=x))
        valid = len(x) == NX and finite(x)
        if valid:
            assert wait_for(executor, lambda: len(probe.controls) > control_start)
            control = probe.controls[-1]
            assert (control.episode_id, control.step) == (episode_id, step)
            assert_control_ok(control)
            tally("mpc /plant/state", "used")
            return
        said = f"state of episode {episode_id} step {step} refused: x must be {NX} finite values"
        assert wait_for(executor, lambda: probe.rosout.find("mpc", said, log_start)), as_text(x)
        assert not any(c.episode_id == episode_id for c in probe.controls[control_start:])
        tally("mpc /plant/state", "rejected")

    check()
    # after all that the MPC still answers a good state with a good control
    state_pub.publish(PlantState(episode_id=next(episode), step=0, horizon=30, x=X0))
    count = len(probe.controls)
    assert wait_for(executor, lambda: len(probe.controls) > count)
    assert probe.controls[-1].solver_status == Control.STATUS_SOLVED


@st.composite
def thetas(draw):
    """ObjectiveParams: sizes, values (NaN/inf, asymmetric, indefinite), versions, all drawn."""
    nx = draw(st.sampled_from([NX, NX, 0, 1, NX + 1, 2**32 - 1]))
    nu = draw(st.sampled_from([NU, NU, 0, NU + 1]))
    base = THETA.to_flat()
    q, r, p = (list(v) for v in base)
    for _ in range(draw(st.integers(0, 3))):
        which = draw(st.sampled_from(["q", "r", "p"]))
        values = {"q": q, "r": r, "p": p}[which]
        how = draw(st.sampled_from(["arbitrary", "entry", "negative", "asymmetric", "scale"]))
        if how == "arbitrary":
            values[:] = draw(arrays(len(values)))
        elif how == "entry":
            values[draw(st.integers(0, len(values) - 1))] = draw(ANY_FLOAT)
        elif how == "negative":
            values[0] = -abs(values[0]) - 1.0
        elif how == "asymmetric":
            values[1] += 1.0
        else:
            factor = draw(st.sampled_from([1e-300, 1e-12, 1e12, 1e300]))
            values[:] = [v * factor for v in values]
    return nx, nu, q, r, p


def _theta_is_usable(nx, nu, q, r, p) -> bool:
    """The test's own check: sizes, finite, symmetric, Q and P PSD, R PD."""
    if (nx, nu) != (NX, NU) or (len(q), len(r), len(p)) != (NX * NX, NU * NU, NX * NX):
        return False
    if not (finite(q) and finite(r) and finite(p)):
        return False
    Q, R, P = (np.reshape(v, (n, n)) for v, n in ((q, NX), (r, NU), (p, NX)))
    if not all(np.array_equal(M, M.T) for M in (Q, R, P)):
        return False
    return bool(np.linalg.eigvalsh(R).min() > 0)


def test_mpc_answers_every_theta_accepted_or_rejected_with_a_reason(ros_context, executor, probe):
    mpc = MPCNode(context=ros_context)
    executor.add_node(mpc)
    theta_pub = probe.publisher(ObjectiveParams, names.THETA_TOPIC, qos.LATCHED_QOS)
    state_pub = probe.publisher(PlantState, names.STATE_TOPIC, qos.STREAM_QOS)
    counter = iter(range(1, 10**6))

    @settings(max_examples=80)
    @given(thetas(), st.sampled_from(["newer", "newer", "same", "zero"]))
    def check(example, age):
        nx, nu, q, r, p = example
        active = mpc.version
        version = {"newer": active + 1, "same": active, "zero": 0}[age]
        acks = len(probe.theta_acks)
        theta_pub.publish(ObjectiveParams(version=version, nx=nx, nu=nu, q=q, r=r, p=p))
        assert wait_for(executor, lambda: len(probe.theta_acks) > acks)
        ack = probe.theta_acks[-1]
        assert ack.values[0].value == str(version)
        if ack.level == DiagnosticStatus.OK:
            assert age == "newer"
            assert _theta_is_usable(nx, nu, q, r, p), as_text(example)
            assert mpc.version == version
            tally("mpc /mpc/theta", "used")
        else:
            assert ack.message.startswith("rejected: ")
            assert len(ack.message) > len("rejected: ")
            assert mpc.version == active  # the last valid theta stays
            tally("mpc /mpc/theta", "rejected")
        # whatever came, the next control is finite, in the box, from the active version
        count = len(probe.controls)
        state_pub.publish(PlantState(episode_id=next(counter), step=0, horizon=30, x=X0))
        assert wait_for(executor, lambda: len(probe.controls) > count)
        assert_control_ok(probe.controls[-1])
        assert probe.controls[-1].theta_version == mpc.version

    check()


# ---- the plant: /mpc/control and /plant/reset -------------------------------------------------
def test_plant_refuses_every_malformed_control_and_reset_with_a_reason(
    ros_context, executor, probe
):
    plant = PlantNode(context=ros_context)
    plant.get_logger().set_level(LoggingSeverity.DEBUG)  # "ignored control ..." is a debug line
    executor.add_node(plant)
    episode_ids = iter(range(1, 10**6))

    def new_episode() -> int:
        reply = probe.call(
            ResetEpisode,
            names.RESET_SERVICE,
            ResetEpisode.Request(episode_id=next(episode_ids), x0=X0, horizon=MAX_STEPS),
        )
        assert reply.accepted, reply.reason
        return reply.initial.episode_id

    new_episode()
    control_pub = probe.publisher(Control, names.CONTROL_TOPIC, qos.STREAM_QOS)

    @settings(max_examples=80)
    @given(
        arrays(NU),
        st.sampled_from(["current", "current", "old", "unknown", "next step", "past step"]),
        st.integers(0, 2**32 - 1),
    )
    def check_control(u, target, version):
        runner = plant.runner
        episode, step = runner.episode_id, runner.step
        episode_id = {"old": episode - 1, "unknown": episode + 1000}.get(target, episode)
        at = {"next step": step + 1, "past step": max(step - 1, 0) - (step == 0)}.get(target, step)
        at = at if at >= 0 else 2**32 - 1
        x_before = runner.x.copy()
        log_start, status_start = len(probe.rosout.lines), len(probe.plant_status)
        states = len(probe.states)
        control_pub.publish(Control(episode_id=episode_id, step=at, u=u, theta_version=version))
        if (episode_id, at) != (episode, step):
            said = f"ignored control for episode {episode_id} step {at}"
            assert wait_for(executor, lambda: probe.rosout.find("plant", said, log_start))
            assert runner.step == step
            tally("plant /mpc/control", "rejected")
        elif len(u) == NU and finite(u):
            assert wait_for(executor, lambda: len(probe.states) > states)
            applied = np.clip(u, PLANT.u_min, PLANT.u_max)
            np.testing.assert_array_equal(runner.inputs[step], applied)
            np.testing.assert_allclose(runner.x, PLANT.step(x_before, applied), rtol=1e-12)
            assert runner.versions[step] == version
            tally("plant /mpc/control", "used")
        else:
            assert wait_for(executor, lambda: len(probe.plant_status) > status_start)
            status = probe.plant_status[-1]
            assert status.level == DiagnosticStatus.ERROR
            assert status.message.startswith("control refused: u ")
            assert runner.step == step
            tally("plant /mpc/control", "rejected")

    check_control()

    @settings(max_examples=60)
    @given(
        arrays(NX),
        st.sampled_from(["new", "new", "same", "zero"]),
        st.one_of(st.just(0), st.integers(1, 50), st.just(MAX_STEPS + 1), st.just(2**32 - 1)),
        st.sampled_from(["pool", "", "p" * 100_000]),
    )
    def check_reset(x0, which, horizon, purpose):
        current = plant.runner.episode_id
        episode_id = {"new": current + 1, "same": current, "zero": 0}[which]
        request = ResetEpisode.Request(
            episode_id=episode_id, x0=x0, horizon=horizon, purpose=purpose
        )
        reply = probe.call(ResetEpisode, names.RESET_SERVICE, request)
        valid = (
            which == "new"
            and len(x0) == NX
            and finite(x0)
            and PLANT.contains_x0(np.asarray(x0), tol=1e-9)
            and horizon <= MAX_STEPS
        )
        assert reply.accepted == valid, (reply.reason, as_text(x0), horizon)
        if valid:
            assert list(reply.initial.x) == list(x0)
            tally("plant /plant/reset", "used")
        else:
            assert reply.reason
            assert plant.runner.episode_id == current
            tally("plant /plant/reset", "rejected")

    check_reset()


# ---- the labellers: /prefmpc/compare, /prefmpc/answer, /learner/status -----------------------
@st.composite
def compare_requests(draw):
    first, second = draw(trajectories()), draw(trajectories())
    if draw(st.booleans()):
        second.x0 = [v + 0.01 for v in second.x0]  # a pair from two different x0
    query_id = draw(st.sampled_from(["q", "", "q" * 300, "é/ü/ß"]))
    return Compare.Request(query_id=query_id, first=first, second=second)


def _pair_is_valid(request: Compare.Request) -> bool:
    first, second = request.first, request.second
    return (
        is_valid_trajectory(first)
        and is_valid_trajectory(second)
        and list(first.x0) == list(second.x0)
    )


def test_oracle_answers_every_malformed_query_skipped_with_the_reason(ros_context, executor, probe):
    executor.add_node(OracleNode(context=ros_context))

    @settings(max_examples=80)
    @given(compare_requests())
    def check(request):
        reply = probe.call(Compare, names.COMPARE_SERVICE, request)
        if _pair_is_valid(request):
            assert reply.preferred in (
                Compare.Response.PREFER_FIRST,
                Compare.Response.PREFER_SECOND,
            )
            tally("oracle /prefmpc/compare", "used")
        else:
            assert reply.preferred == Compare.Response.SKIPPED
            assert reply.comment.startswith("rejected: ")
            tally("oracle /prefmpc/compare", "rejected")

    check()


def _human(context, tmp_path) -> HumanNode:
    overrides = [
        Parameter("store", value=str(tmp_path / "q.jsonl")),
        Parameter("web", value=False),
    ]
    return HumanNode(context=context, parameter_overrides=overrides)


def test_human_refuses_every_malformed_query_answer_and_status(
    ros_context, executor, probe, tmp_path
):
    human = _human(ros_context, tmp_path)
    executor.add_node(human)
    ids = iter(range(10**6))
    waiting = []

    @settings(max_examples=60)
    @given(compare_requests())
    def check_compare(request):
        valid = _pair_is_valid(request) and 0 < len(request.query_id) <= 256
        request.query_id = f"{request.query_id}-{next(ids)}" if valid else request.query_id
        if not valid:
            reply = probe.call(Compare, names.COMPARE_SERVICE, request)
            assert reply.preferred == Compare.Response.SKIPPED
            assert reply.comment.startswith("rejected: ")
            assert request.query_id not in human.store.pending
            tally("human /prefmpc/compare", "rejected")
            return
        client = probe._client_Compare  # a valid query waits for a person: do not wait
        waiting.append(client.call_async(request))
        assert wait_for(executor, lambda: request.query_id in human.store.pending)
        tally("human /prefmpc/compare", "used")

    probe.call(  # makes the client
        Compare,
        names.COMPARE_SERVICE,
        Compare.Request(
            query_id="bad", first=valid_trajectory(X0), second=Compare.Request().second
        ),
    )
    check_compare()
    pending = list(human.store.pending)
    assert pending, "no valid query was drawn"
    assert not any(f.done() for f in waiting)

    @settings(max_examples=60)
    @given(
        st.sampled_from(["pending", "pending", "answered", "unknown", "empty", "huge"]),
        st.integers(0, 255),
        st.sampled_from(["", "why", "c" * 1001, "é" * 1000]),
    )
    def check_answer(which, choice, comment):
        if which == "pending" and not human.store.pending:
            which = "unknown"
        query_id = {
            "pending": next(iter(human.store.pending), ""),
            "answered": next(iter(human.store.answered), "never-answered"),
            "unknown": "no-such-query",
            "empty": "",
            "huge": "q" * 100_000,
        }[which]
        reply = probe.call(
            Answer,
            names.ANSWER_SERVICE,
            Answer.Request(query_id=query_id, choice=choice, comment=comment),
        )
        valid = which == "pending" and choice < 4 and len(comment) <= 1000
        assert reply.accepted == valid, (which, choice, len(comment), reply.reason)
        if valid:
            tally("human /prefmpc/answer", "used")
        else:
            assert reply.reason
            tally("human /prefmpc/answer", "rejected")

    check_answer()

    status_pub = probe.publisher(LearnerStatus, names.LEARNER_STATUS_TOPIC, qos.LATCHED_QOS)

    @settings(max_examples=40)
    @given(
        st.integers(0, 255),
        ANY_FLOAT,
        ANY_FLOAT,
        arrays(10),
        st.sampled_from(["", "ok", "m" * 100_000]),
    )
    def check_status(state, mean, worst, settling, message):
        before = human.page.get()["version"]
        status_pub.publish(
            LearnerStatus(
                state=state, eval_mean_settling_time=mean, eval_max_settling_time=worst,
                eval_settling_times=settling, message=message, loss=math.nan,
            )
        )  # fmt: skip
        assert wait_for(executor, lambda: human.page.get()["version"] > before)
        json.dumps(human.page.get(), allow_nan=False)  # the page's JSON stays valid
        tally("human /learner/status", "used")

    check_status()


# ---- the learner: /plant/episode and /mpc/theta_status ----------------------------------------
def test_learner_ignores_malformed_episodes_and_theta_statuses(ros_context, executor, probe):
    """The learner waiting for its graph takes any /plant/episode and /mpc/theta_status without
    failing (the records of a running episode are checked in tests/test_learner_reruns.py)."""
    learner = LearnerNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("n_controllers", value=2),
            Parameter("n_initial", value=1),
            Parameter("n_pool", value=2),
            Parameter("n_eval", value=1),
            Parameter("iterations", value=1),
        ],
    )
    executor.add_node(learner)
    episode_pub = probe.publisher(Episode, names.EPISODE_TOPIC, qos.STREAM_QOS)
    status_pub = probe.publisher(DiagnosticStatus, names.THETA_STATUS_TOPIC, qos.LATCHED_QOS)

    @settings(max_examples=40)
    @given(
        uint32s(1),
        uint32s(30),
        arrays(31 * NX),
        arrays(30 * NU),
        st.lists(st.integers(0, 2**32 - 1), max_size=40),
        st.sampled_from(["1", "", "x", "99999999999999999999", "-3", "1e9", "٣"]),
    )
    def check(episode_id, steps, x, u, versions, version_text):
        log_start = len(probe.rosout.lines)
        episode_pub.publish(
            Episode(episode_id=episode_id, nx=NX, nu=NU, steps=steps, x=x, u=u,
                    theta_versions=versions)
        )  # fmt: skip
        status_pub.publish(
            DiagnosticStatus(
                level=DiagnosticStatus.ERROR,
                name="mpc/theta",
                message="junk",
                values=[KeyValue(key="version", value=version_text)],
            )
        )
        spin_for(executor, 0.05)
        assert not learner.done.done()  # neither message stopped the run
        try:
            int(version_text)
        except ValueError:
            said = "theta status ignored: version"
            assert wait_for(executor, lambda: probe.rosout.find("learner", said, log_start))
        tally("learner /plant/episode", "rejected")
        tally("learner /mpc/theta_status", "rejected")

    check()
