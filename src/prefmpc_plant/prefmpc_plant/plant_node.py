"""The plant node: the only integrator of the dynamics in the graph, and its clock.

In lockstep mode it steps when the control for the current step arrives and publishes /clock,
so a run is as fast as the loop and deterministic; in realtime mode a wall-clock timer steps it
and a late control counts as missed (the previous input held), as a real actuator would do.

Any plant of the registry runs here (`model`: a name, a YAML file or package.module:factory).
A nonlinear plant that leaves its recoverable region holds its state for the rest of the episode
(`prefmpc_plant.nonlinear`); the node says so once on /plant/status (WARN, with the step as
``left_region_step``), and again in the episode's "done". A step of the plant that fails stops
the episode with the reason on /plant/status (ERROR) and in the log; the node keeps serving
resets (the learner reruns the lost episode, then stops with every label kept).
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.service_introspection import ServiceIntrospectionState
from rosgraph_msgs.msg import Clock

from prefmpc_common import names, qos
from prefmpc_common.messages import time_message, vector
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import spin_node
from prefmpc_msgs.msg import Control, Episode, PlantState
from prefmpc_msgs.srv import ResetEpisode
from prefmpc_plant.episode import EpisodeError, EpisodeRunner
from prefmpc_plant.messages import episode_message, state_message
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig
from prefmpc_plant.nonlinear import PlantStepError

MODES = ("lockstep", "realtime")


class PlantNode(GraphNode):
    """Simulates a plant episode by episode for the MPC and the learner."""

    def __init__(self, **kwargs) -> None:
        super().__init__("plant", **kwargs)
        self.mode = self.declare(
            "mode", "lockstep", "lockstep (step on each control, publish /clock) or realtime"
        )
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        n_steps = self.declare("n_steps", 30, "steps of an episode when /plant/reset gives 0")
        plant = self.declare_dataclass(PlantConfig, PLANT_SETTINGS).plant()
        self.runner = EpisodeRunner(plant, n_steps)
        # realtime: (u, theta version) received for the current step, if any
        self.pending: tuple[np.ndarray, int] | None = None
        # Filled and published every tick (a publisher copies the message it is given).
        self.clock_msg = Clock()
        self.state_msg = PlantState()

        self.state_pub = self.create_publisher(PlantState, names.STATE_TOPIC, qos.STREAM_QOS)
        self.episode_pub = self.create_publisher(Episode, names.EPISODE_TOPIC, qos.STREAM_QOS)
        self.status_pub = self.create_publisher(
            DiagnosticStatus, names.PLANT_STATUS_TOPIC, qos.STREAM_QOS
        )
        self.clock_pub = (
            self.create_publisher(Clock, names.CLOCK_TOPIC, qos.CLOCK_QOS)
            if self.mode == "lockstep"
            else None
        )
        self.create_subscription(Control, names.CONTROL_TOPIC, self.on_control, qos.STREAM_QOS)
        self.reset_srv = self.create_service(ResetEpisode, names.RESET_SERVICE, self.on_reset)
        self.reset_srv.configure_introspection(
            self.get_clock(), qos.EVENT_QOS, ServiceIntrospectionState.CONTENTS
        )
        self.timer = (
            self.create_timer(self.runner.plant.Ts, self.on_timer)
            if self.mode == "realtime"
            else None
        )
        self.get_logger().info(
            f"plant {self.runner.plant.name} (nx={self.runner.plant.nx}, "
            f"nu={self.runner.plant.nu}, Ts={self.runner.plant.Ts} s), {self.mode} mode"
        )

    def stamp(self):
        if self.clock_pub is not None:
            return time_message(self.runner.sim_time)
        return self.get_clock().now().to_msg()

    def publish_state(self) -> None:
        if self.clock_pub is not None:
            stamp = time_message(self.runner.sim_time, self.clock_msg.clock)
            self.clock_pub.publish(self.clock_msg)
        else:
            stamp = self.get_clock().now().to_msg()
        self.state_pub.publish(state_message(self.runner, stamp, self.state_msg))
        if not self.runner.active:
            self.episode_pub.publish(episode_message(self.runner, stamp))
            self.report(f"episode {self.runner.episode_id} done", DiagnosticStatus.OK)

    def report(self, message: str, level: bytes) -> None:
        runner = self.runner
        values = [
            KeyValue(key="episode_id", value=str(runner.episode_id)),
            KeyValue(key="step", value=str(runner.step)),
            KeyValue(key="missed_controls", value=str(runner.missed)),
        ]
        if runner.left_at is not None:
            values.append(KeyValue(key="left_region_step", value=str(runner.left_at)))
        self.status_pub.publish(
            DiagnosticStatus(level=level, name="plant", message=message, values=values)
        )

    def advance(self, step) -> bool:
        """Run one of the runner's steps (`step()`); False when the plant's step failed, which
        ends the episode (reported, logged) and leaves the node serving resets."""
        left = self.runner.left_at
        try:
            step()
        except PlantStepError as exc:
            self.get_logger().error(f"episode {self.runner.episode_id} stopped: {exc}")
            self.report(f"plant step failed: {exc}", DiagnosticStatus.ERROR)
            self.runner.n_steps = self.runner.step  # no more inputs: the episode is lost
            self.pending = None
            return False
        if left is None and self.runner.left_at is not None:
            message = (
                f"episode {self.runner.episode_id} left the recoverable region at step "
                f"{self.runner.left_at}; its state is held to the end"
            )
            self.get_logger().info(message)
            self.report(message, DiagnosticStatus.WARN)
        return True

    def on_reset(self, request: ResetEpisode.Request, response: ResetEpisode.Response):
        try:
            self.runner.start(
                request.episode_id, vector(request.x0), request.horizon, request.purpose
            )
        except EpisodeError as exc:
            response.accepted = False
            response.reason = str(exc)
            self.get_logger().warning(f"reset refused: {exc}")
            return response
        self.pending = None
        response.accepted = True
        response.initial = state_message(self.runner, self.stamp())
        self.publish_state()
        return response

    def on_control(self, msg: Control) -> None:
        runner = self.runner
        if not runner.active or msg.episode_id != runner.episode_id or msg.step != runner.step:
            self.get_logger().debug(
                f"ignored control for episode {msg.episode_id} step {msg.step} "
                f"(current: episode {runner.episode_id} step {runner.step})"
            )
            return
        try:
            u = runner.applied_input(vector(msg.u))  # checks the input
        except EpisodeError as exc:
            self.get_logger().error(f"control refused: {exc}")
            self.report(f"control refused: {exc}", DiagnosticStatus.ERROR)
            return
        if self.mode == "realtime":
            self.pending = (u, msg.theta_version)
        elif self.advance(lambda: runner.advance(u, msg.theta_version)):
            self.publish_state()

    def on_timer(self) -> None:
        runner = self.runner
        if not runner.active:
            return
        if self.pending is None:
            if not self.advance(runner.advance_holding):
                return
            self.get_logger().warning(
                f"episode {runner.episode_id}: no control for step {runner.step - 1}; "
                f"held the previous input ({runner.missed} missed)"
            )
            self.report("missed control", DiagnosticStatus.WARN)
        else:
            pending, self.pending = self.pending, None
            if not self.advance(lambda: runner.advance(*pending)):
                return
        self.publish_state()


def main(args: list[str] | None = None) -> int:
    return spin_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
