"""The MPC node: the only solver in the graph, a thin layer over `prefmpc_mpc.mpc.MPC`.

Each theta is acknowledged (accepted, or rejected with the reason while the last valid one stays
in use) so that the learner knows which version produced each control. A control is never
non-finite: the plant would refuse it and the episode would be lost (see docs/faults.md).
"""

from __future__ import annotations

import math
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from prefmpc_common import names, qos
from prefmpc_common.messages import vector
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import spin_node
from prefmpc_mpc.messages import control_message, solver_status, theta_from_message
from prefmpc_mpc.mpc import MPC, MPC_SETTINGS, MPCConfig
from prefmpc_mpc.theta import InvalidThetaError
from prefmpc_msgs.msg import Control, ObjectiveParams, PlantState
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig


class MPCNode(GraphNode):
    """Answers every plant state with the MPC input for the current theta."""

    def __init__(self, **kwargs) -> None:
        super().__init__("mpc", **kwargs)
        self.config = self.declare_dataclass(MPCConfig, MPC_SETTINGS)
        self.plant = self.declare_dataclass(PlantConfig, PLANT_SETTINGS).plant()
        self.mpc: MPC | None = None  # built on the first valid theta
        self.version = 0
        self.episode_id = 0
        self.zero_u = np.zeros(self.plant.nu)
        self.control = Control()  # filled and published every tick (publishing copies it)

        self.control_pub = self.create_publisher(Control, names.CONTROL_TOPIC, qos.STREAM_QOS)
        self.theta_status_pub = self.create_publisher(
            DiagnosticStatus, names.THETA_STATUS_TOPIC, qos.LATCHED_QOS
        )
        self.create_subscription(PlantState, names.STATE_TOPIC, self.on_state, qos.STREAM_QOS)
        self.create_subscription(ObjectiveParams, names.THETA_TOPIC, self.on_theta, qos.LATCHED_QOS)

    def on_theta(self, msg: ObjectiveParams) -> None:
        try:
            if msg.version <= self.version:
                raise InvalidThetaError(
                    f"version {msg.version} is not newer than the current {self.version}"
                )
            theta = theta_from_message(msg)
            if self.mpc is None:
                self.mpc = MPC(
                    self.plant, theta, self.config.horizon, max_iter=self.config.max_iter
                )
            else:
                self.mpc.set_theta(theta)
        except (InvalidThetaError, ValueError) as exc:
            self.get_logger().error(f"theta version {msg.version} rejected: {exc}")
            self.acknowledge(msg.version, DiagnosticStatus.ERROR, f"rejected: {exc}")
            return
        self.version = msg.version  # set_theta reset the warm start: the next solve is cold
        self.acknowledge(msg.version, DiagnosticStatus.OK, "accepted")

    def acknowledge(self, version: int, level: bytes, message: str) -> None:
        self.theta_status_pub.publish(
            DiagnosticStatus(
                level=level,
                name="mpc/theta",
                message=message,
                values=[
                    KeyValue(key="version", value=str(version)),
                    KeyValue(key="active_version", value=str(self.version)),
                ],
            )
        )

    def on_state(self, state: PlantState) -> None:
        if state.step >= state.horizon:
            return  # the episode's final state needs no input
        if len(state.x) != self.plant.nx or not all(map(math.isfinite, state.x)):
            self.get_logger().error(
                f"state of episode {state.episode_id} step {state.step} refused: x must be "
                f"{self.plant.nx} finite values, got {len(state.x)}"
                f"{'' if len(state.x) != self.plant.nx else ' with non-finite ones'}"
            )
            return
        if self.mpc is None:
            msg = control_message(state, self.zero_u, 0)
            msg.solver_status = Control.STATUS_NO_THETA
            msg.solver_status_text = "no valid theta received yet"
            self.control_pub.publish(msg)
            return
        if state.episode_id != self.episode_id:
            self.mpc.reset()  # episodes are independent of what ran before
            self.episode_id = state.episode_id
        solution = self.mpc.solve(vector(state.x))
        u, status = solution.u, solver_status(solution)
        if not np.isfinite(u).all():
            u, status = self.zero_u, Control.STATUS_FAILED
        msg = control_message(state, u, self.version, self.control)
        msg.solver_status = status
        msg.solver_status_text = solution.status
        msg.iterations = solution.iterations
        msg.solve_time = solution.solve_time
        self.control_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(MPCNode, args)


if __name__ == "__main__":
    sys.exit(main())
