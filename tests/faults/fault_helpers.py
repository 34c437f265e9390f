"""Pieces of the fault suite: a probe node that sees what the nodes say (/rosout, statuses,
controls), Hypothesis strategies of malformed messages, real file systems that are read-only or
full (tmpfs, mounted by root), and the tally of injected faults."""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from hypothesis import strategies as st
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from prefmpc_common import names, qos
from prefmpc_mpc.theta import Theta
from prefmpc_msgs.msg import Control, PlantState, Trajectory
from prefmpc_plant.episode import MAX_STEPS
from prefmpc_plant.model import DEFAULT_PLANT, make_plant

PLANT = make_plant(DEFAULT_PLANT, 0.0)
NX, NU = PLANT.nx, PLANT.nu
HUGE = 200_000  # values of a "huge" array (1.6 MB): far more than any field needs
# kind -> {"injected": n, "rejected": n, "accepted": n, ...}; written to artifacts/faults.json
TALLY: dict[str, Counter] = defaultdict(Counter)
ROSOUT_QOS = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
)


ROOT = os.geteuid() == 0  # only root mounts the tmpfs file systems of the storage faults


def _mount(path: Path, options: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
        capture_output=True,
        check=False,
    )
    return done.returncode == 0


@contextlib.contextmanager
def tmpfs(path: Path, options: str):
    """A tmpfs with `options` (e.g. "ro,size=64k") on `path`: True, or False when it cannot be
    mounted (not root); unmounted after."""
    if not (ROOT and _mount(path, options)):
        yield False
        return
    try:
        yield True
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def fill_up(folder: Path) -> Path:
    """Fill the file system of `folder` to its last bytes with the file `folder`/filler."""
    filler = folder / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        with contextlib.suppress(OSError):
            while os.write(fd, b"\0" * 65536):
                pass
        with contextlib.suppress(OSError):
            while os.write(fd, b"\0" * 512):
                pass
    finally:
        os.close(fd)
    return filler


def tally(kind: str, outcome: str) -> None:
    TALLY[kind]["injected"] += 1
    TALLY[kind][outcome] += 1


class Rosout:
    """Every log line the nodes publish on /rosout, as (logger name, level, text)."""

    def __init__(self, node: Node) -> None:
        self.lines: list[tuple[str, int, str]] = []
        node.create_subscription(Log, "/rosout", self.on_log, ROSOUT_QOS)

    def on_log(self, msg: Log) -> None:
        self.lines.append((msg.name, msg.level, msg.msg))

    def find(self, name: str, text: str, start: int = 0) -> str | None:
        """The first line of logger `name` from index `start` that contains `text`."""
        return next((m for n, _, m in self.lines[start:] if n == name and text in m), None)


def spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def wait_for(executor, done, timeout: float = 10.0) -> bool:
    """Spin until `done()` holds; False after `timeout` s (the caller says what was missing)."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def finite(values) -> bool:
    return all(map(math.isfinite, values))


# ---- strategies -------------------------------------------------------------------------------
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
BAD_FLOAT = st.sampled_from([math.nan, math.inf, -math.inf])
_HUGE_ZEROS = [0.0] * HUGE


def arrays(size: int):
    """float64[] values meant to have `size` entries: mostly wrong (sizes 0..2 size+3, huge,
    NaN/inf, absurd magnitudes), sometimes right."""
    right = st.lists(
        st.floats(-0.2, 0.2, allow_nan=False), min_size=size, max_size=size
    )  # a plausible value
    return st.one_of(
        st.lists(ANY_FLOAT, max_size=2 * size + 3),
        st.just([]),
        st.just(_HUGE_ZEROS),
        right,
        right.flatmap(lambda v: st.integers(0, size - 1).flatmap(
            lambda i: BAD_FLOAT.map(lambda b: [*v[:i], b, *v[i + 1 :]])
        )) if size else st.just([math.nan]),
        st.lists(st.sampled_from([1e300, -1e300, 1e-300, 5e-324]), min_size=size, max_size=size),
    )  # fmt: skip


def uint32s(sensible: int):
    return st.one_of(
        st.just(0), st.just(sensible), st.integers(0, 3 * sensible + 3), st.just(2**32 - 1)
    )


def valid_trajectory(x0: list[float], steps: int = 6, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.1, size=(steps + 1, NX))
    x[0] = x0
    u = rng.uniform(-1.0, 1.0, size=(steps, NU))
    return Trajectory(
        nx=NX, nu=NU, steps=steps, x=x.ravel().tolist(), u=u.ravel().tolist(),
        x0=list(x0), controller=f"c{seed}", theta_version=seed, episode_id=seed,
    )  # fmt: skip


X0 = [0.1, -0.1, 0.05, 0.0, 0.02, -0.02]


@st.composite
def trajectories(draw) -> Trajectory:
    """A Trajectory message from the fixed X0: valid, or broken in one or more ways."""
    msg = valid_trajectory(X0, steps=draw(st.integers(1, 8)), seed=draw(st.integers(0, 50)))
    for _ in range(draw(st.integers(0, 3))):
        what = draw(st.sampled_from(["nx", "nu", "steps", "x", "u", "x0", "huge", "long"]))
        if what in ("nx", "nu", "steps"):
            setattr(msg, what, draw(uint32s(getattr(msg, what))))
        elif what == "huge":  # sizes that claim more than an episode may have
            msg.steps = MAX_STEPS + 1
        elif what == "long":
            msg.controller = "c" * draw(st.sampled_from([0, 300, 100_000]))
        else:
            msg_size = {"x": (msg.steps + 1) * msg.nx, "u": msg.steps * msg.nu, "x0": msg.nx}
            setattr(msg, what, draw(arrays(min(msg_size[what], 64))))
    return msg


def is_valid_trajectory(msg: Trajectory) -> bool:
    """The test's own check of a Trajectory (independent of the nodes' code)."""
    nx, nu, steps = msg.nx, msg.nu, msg.steps
    if nx != NX or nu != NU or not 1 <= steps <= MAX_STEPS:
        return False
    if (len(msg.x), len(msg.u), len(msg.x0)) != ((steps + 1) * nx, steps * nu, nx):
        return False
    return finite(msg.x) and finite(msg.u) and list(msg.x[:nx]) == list(msg.x0)


THETA = Theta.diagonal([10.0] * 3 + [1.0] * 3, [0.1, 0.1], [20.0] * 6)
STATUSES = {
    Control.STATUS_SOLVED,
    Control.STATUS_INACCURATE,
    Control.STATUS_MAX_ITER,
    Control.STATUS_FAILED,
}


def assert_control_ok(control: Control) -> None:
    """Finite, inside the input box, with a defined status (a fallback says so)."""
    u = np.asarray(control.u)
    assert u.shape == (NU,)
    assert np.isfinite(u).all(), control
    assert (u >= PLANT.u_min).all(), control
    assert (u <= PLANT.u_max).all(), control
    assert control.solver_status in STATUSES | {Control.STATUS_NO_THETA}
    if control.solver_status == Control.STATUS_FAILED:
        assert control.solver_status_text.endswith("(fallback)")


class Probe:
    """A node of the test: publishers and clients made on demand, what the graph says kept."""

    def __init__(self, context, executor) -> None:
        self.node = rclpy.create_node("fault_probe", context=context)
        executor.add_node(self.node)
        self.executor = executor
        self.rosout = Rosout(self.node)
        self.controls: list[Control] = []
        self.theta_acks: list[DiagnosticStatus] = []
        self.plant_status: list[DiagnosticStatus] = []
        self.states: list[PlantState] = []
        sub = self.node.create_subscription
        sub(Control, names.CONTROL_TOPIC, self.controls.append, qos.STREAM_QOS)
        sub(DiagnosticStatus, names.THETA_STATUS_TOPIC, self.theta_acks.append, qos.LATCHED_QOS)
        sub(DiagnosticStatus, names.PLANT_STATUS_TOPIC, self.plant_status.append, qos.STREAM_QOS)
        sub(PlantState, names.STATE_TOPIC, self.states.append, qos.STREAM_QOS)

    def publisher(self, msg_type, topic: str, qos):
        pub = self.node.create_publisher(msg_type, topic, qos)
        assert wait_for(self.executor, lambda: pub.get_subscription_count() > 0)
        return pub

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        client = getattr(self, f"_client_{srv_type.__name__}", None)
        if client is None:
            client = self.node.create_client(srv_type, name)
            setattr(self, f"_client_{srv_type.__name__}", client)
            assert wait_for(self.executor, client.service_is_ready)
        future = client.call_async(request)
        assert wait_for(self.executor, future.done, timeout), f"no reply to {as_text(request)}"
        return future.result()


def as_text(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."
