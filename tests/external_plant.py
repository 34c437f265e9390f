"""An external plant for `prefmpc run --external-plant`, written from docs/plants.md ("A plant
behind ROS") alone: it imports prefmpc's messages, never its plant node or its plant models.

It simulates a 1 kg cart on a frictionless line (the double integrator, sampled at 0.2 s) in
lockstep: it steps when the control of the current step arrives and publishes /clock.
``--stop-after N``: after N complete episodes it goes silent (alive, accepting resets,
publishing nothing), as a simulator that hangs. Run as
``python tests/external_plant.py [--stop-after N]``; it ends on SIGINT or after ``--lifetime``
seconds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from prefmpc_msgs.msg import Control, Episode, PlantState
from prefmpc_msgs.srv import ResetEpisode

TS = 0.2
A = np.array([[1.0, TS], [0.0, 1.0]])
B = np.array([[TS * TS / 2.0], [TS]])
C = np.array([[1.0, 0.0]])
U_MAX = 1.0
X0_MAX = np.array([0.5, 0.1])
DEFAULT_STEPS = 30
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class Cart(Node):
    def __init__(self, stop_after: int) -> None:
        super().__init__("my_cart")
        self.stop_after = stop_after
        self.finished = 0  # complete episodes
        self.ticks = 0  # steps over all episodes: sim time = ticks x TS
        self.episode_id = 0
        self.step = 0
        self.horizon = 0
        self.purpose = ""
        self.x = np.zeros((1, 2))
        self.u = np.zeros((0, 1))
        self.versions: list[int] = []
        self.state_pub = self.create_publisher(PlantState, "/plant/state", QOS)
        self.episode_pub = self.create_publisher(Episode, "/plant/episode", QOS)
        self.clock_pub = self.create_publisher(Clock, "/clock", QOS)
        self.create_subscription(Control, "/mpc/control", self.on_control, QOS)
        self.create_service(ResetEpisode, "/plant/reset", self.on_reset)

    @property
    def silent(self) -> bool:
        return self.finished >= self.stop_after

    def stamp(self):
        clock = Clock()
        seconds = self.ticks * TS
        clock.clock.sec = int(seconds)
        clock.clock.nanosec = round((seconds - int(seconds)) * 1e9)
        return clock

    def state(self) -> PlantState:
        msg = PlantState(episode_id=self.episode_id, step=self.step, horizon=self.horizon)
        msg.header.stamp = self.stamp().clock
        x = self.x[self.step]
        msg.x = x.tolist()
        msg.y = (C @ x).tolist()
        return msg

    def publish(self) -> None:
        self.clock_pub.publish(self.stamp())
        self.state_pub.publish(self.state())

    def on_reset(self, request, response):
        x0 = np.asarray(request.x0, dtype=float)
        if x0.shape != (2,) or np.any(np.abs(x0) > X0_MAX + 1e-9):
            response.accepted = False
            response.reason = f"x0 must be 2 values within +-{X0_MAX.tolist()}"
            return response
        self.episode_id = request.episode_id
        self.horizon = request.horizon or DEFAULT_STEPS
        self.purpose = request.purpose
        self.step = 0
        self.x = np.zeros((self.horizon + 1, 2))
        self.x[0] = x0
        self.u = np.zeros((self.horizon, 1))
        self.versions = []
        response.accepted = True
        response.initial = self.state()
        if not self.silent:  # hung: accepts, then publishes nothing
            self.publish()
        return response

    def on_control(self, msg: Control) -> None:
        if self.silent or msg.episode_id != self.episode_id or msg.step != self.step:
            return  # not the current step (or hung)
        if self.step >= self.horizon:
            return
        u = np.clip(np.asarray(msg.u, dtype=float), -U_MAX, U_MAX)
        t = self.step
        self.u[t] = u
        self.x[t + 1] = A @ self.x[t] + B @ u
        self.versions.append(msg.theta_version)
        self.step += 1
        self.ticks += 1
        self.publish()
        if self.step == self.horizon:
            record = Episode(episode_id=self.episode_id, purpose=self.purpose, nx=2, nu=1,
                             steps=self.horizon, missed_controls=0)  # fmt: skip
            record.header.stamp = self.stamp().clock
            record.x = self.x.ravel().tolist()
            record.u = self.u.ravel().tolist()
            record.theta_versions = self.versions
            self.episode_pub.publish(record)
            self.finished += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--stop-after", type=int, default=10**9, help="episodes, then silence")
    parser.add_argument("--lifetime", type=float, default=600.0, help="seconds, then exit")
    args = parser.parse_args()
    rclpy.init()
    node = Cart(args.stop_after)
    deadline = time.monotonic() + args.lifetime
    try:
        while rclpy.ok() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
