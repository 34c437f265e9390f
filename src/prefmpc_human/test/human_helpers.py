"""Shared pieces of the human node's tests: requests with valid trajectories, a node, a client."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter

from prefmpc_common import names
from prefmpc_human.human_node import HumanNode
from prefmpc_msgs.msg import Trajectory
from prefmpc_msgs.srv import Answer, Compare, Withdraw
from prefmpc_plant.model import DEFAULT_PLANT, make_plant

PLANT = make_plant(DEFAULT_PLANT, 0.0)
NX, NU = PLANT.A.shape[0], PLANT.B.shape[1]
STEPS = 10


def trajectory(seed: int, controller: str) -> Trajectory:
    """A valid trajectory message from a fixed x0 with random-looking values."""
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.1, size=(STEPS + 1, NX))
    x[0] = np.linspace(0.1, -0.1, NX)
    u = rng.uniform(-1.0, 1.0, size=(STEPS, NU))
    return Trajectory(
        nx=NX, nu=NU, steps=STEPS, x=x.ravel().tolist(), u=u.ravel().tolist(),
        x0=x[0].tolist(), controller=controller, theta_version=seed, episode_id=seed,
    )  # fmt: skip


def cartpole_request(query_id: str) -> Compare.Request:
    """Two cart-pole runs from one state: no force (the pole falls, then rests where it left the
    recoverable region) and an LQR of the MPC's model that keeps it up."""
    import scipy.linalg

    from prefmpc_plant.registry import plant_by_name

    plant = plant_by_name("cartpole")
    A, B = plant.A, plant.B
    P = scipy.linalg.solve_discrete_are(A, B, np.eye(4), np.eye(1))
    K = -np.linalg.solve(1.0 + B.T @ P @ B, B.T @ P @ A)
    x0 = [0.0, 0.2, 0.0, 0.2]
    runs = []
    for name, gain in (("no_force", np.zeros((1, 4))), ("lqr", K)):
        x, u = [np.array(x0)], []
        for _ in range(30):
            u.append(np.clip(gain @ x[-1], plant.u_min, plant.u_max))
            x.append(plant.step(x[-1], u[-1]))
        runs.append(
            Trajectory(
                nx=4,
                nu=1,
                steps=30,
                x=np.ravel(x).tolist(),
                u=np.ravel(u).tolist(),
                x0=x0,
                controller=name,
                theta_version=1,
            )
        )
    return Compare.Request(query_id=query_id, first=runs[0], second=runs[1])


def compare_request(query_id: str, seed: int = 1) -> Compare.Request:
    return Compare.Request(
        query_id=query_id, first=trajectory(seed, "c_a"), second=trajectory(seed + 100, "c_b")
    )


def human_node(context, store: Path, web: bool = False, **params) -> HumanNode:
    """A human node on `context` with its store at `store` and, if `web`, a page on a free port
    (`params`: more parameter overrides)."""
    overrides = [
        Parameter("store", value=str(store)),
        Parameter("web", value=web),
        Parameter("port", value=0),
        Parameter("label_budget", value=5),
        *(Parameter(name, value=value) for name, value in params.items()),
    ]
    return HumanNode(context=context, parameter_overrides=overrides)


class Learner(Node):
    """A stand-in learner: asks /prefmpc/compare, answers /prefmpc/answer like a person, and
    serves /prefmpc/withdraw, taking every withdrawal (or refusing with `refusal`)."""

    def __init__(self, context) -> None:
        super().__init__("stand_in_learner", context=context)
        self.compare = self.create_client(Compare, names.COMPARE_SERVICE)
        self.answer = self.create_client(Answer, names.ANSWER_SERVICE)
        self.withdraw = self.create_client(Withdraw, names.WITHDRAW_SERVICE)
        self.create_service(Withdraw, names.WITHDRAW_SERVICE, self.on_withdraw)
        self.withdrawals: list[Withdraw.Request] = []
        self.refusal = ""

    def on_withdraw(self, request: Withdraw.Request, response: Withdraw.Response):
        self.withdrawals.append(request)
        response.accepted = not self.refusal
        response.reason = self.refusal
        response.requery_id = "" if self.refusal else f"{request.query_id}/r1"
        return response

    def ask(self, query_id: str, seed: int = 1):
        return self.compare.call_async(compare_request(query_id, seed))

    def reply(self, query_id: str, choice: int, comment: str = ""):
        return self.answer.call_async(
            Answer.Request(query_id=query_id, choice=choice, comment=comment)
        )


class Spinner:
    """Spins the executor in a thread while the test thread drives the browser."""

    def __init__(self, executor) -> None:
        self.executor, self.stop = executor, threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def __enter__(self) -> Spinner:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()
