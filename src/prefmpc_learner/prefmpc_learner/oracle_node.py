"""The oracle node: an automatic labeller serving /prefmpc/compare with the preference function.

By default the paper's Pi_kappa (eq:results:complex:prefFunc): the shorter settling time wins,
ties broken by the smaller max |u|_inf. Optional noisy teachers (off by default, seeded):
Bradley-Terry rationality `beta` on the settling-time difference, a `flip_prob`, a `tie_band`.
A malformed request is answered SKIPPED with the reason in `comment`; the node keeps serving.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.service_introspection import ServiceIntrospectionState

from prefmpc_common import names, qos
from prefmpc_common.messages import duration_message
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import spin_node
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.messages import MalformedMessageError, trajectory_from_message
from prefmpc_learner.metrics import EPS
from prefmpc_msgs.srv import Compare
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig


def _descriptor(text: str, low: float | None = None, high: float | None = None):
    ranges = [] if low is None else [FloatingPointRange(from_value=low, to_value=high)]
    return ParameterDescriptor(description=text, read_only=True, floating_point_range=ranges)


class OracleNode(GraphNode):
    """Answers preference queries at once with an automatic preference function."""

    def __init__(self, **kwargs) -> None:
        super().__init__("oracle", **kwargs)
        plant = self.declare_dataclass(PlantConfig, PLANT_SETTINGS).plant()
        eps = self.declare_parameter(
            "eps", EPS, _descriptor("settling band |y| <= eps [output units]", 0.0, 1e9)
        ).value
        beta = self.declare_parameter(
            "beta", 0.0, _descriptor("Bradley-Terry rationality [1/step]; 0 = off", 0.0, 1e9)
        ).value
        flip = self.declare_parameter(
            "flip_prob", 0.0, _descriptor("probability of flipping a label", 0.0, 1.0)
        ).value
        tie_band = self.declare_parameter(
            "tie_band", 0.0, _descriptor("settling times this close count as equal", 0.0, 1e9)
        ).value
        seed = self.declare("seed", 0, "seed of the noisy teacher")
        self.sizes = (plant.nx, plant.nu)
        self.preference = PreferenceFunction(
            plant.C,
            eps,
            beta=beta or None,
            flip_prob=flip,
            tie_band=tie_band,
            rng=np.random.default_rng(seed),
        )
        self.answered_by = "oracle:noisy" if self.preference.noisy else "oracle"
        self.service = self.create_service(Compare, names.COMPARE_SERVICE, self.on_compare)
        self.service.configure_introspection(
            self.get_clock(), qos.EVENT_QOS, ServiceIntrospectionState.CONTENTS
        )

    def on_compare(self, request: Compare.Request, response: Compare.Response):
        start = time.perf_counter()
        response.answered_by = self.answered_by
        try:
            first = trajectory_from_message(request.first)
            second = trajectory_from_message(request.second)
            if not np.array_equal(first.x0, second.x0):
                raise MalformedMessageError("the two trajectories start from different x0")
            if {first.x.shape[1], second.x.shape[1]} != {self.sizes[0]} or {
                first.u.shape[1],
                second.u.shape[1],
            } != {self.sizes[1]}:
                raise MalformedMessageError(f"the plant model has nx, nu = {self.sizes}")
        except MalformedMessageError as exc:
            self.get_logger().error(f"query {request.query_id!r} refused: {exc}")
            response.preferred = Compare.Response.SKIPPED
            response.comment = f"rejected: {exc}"
        else:
            better = self.preference.compare(first, second)
            response.preferred = (
                Compare.Response.PREFER_FIRST if better else Compare.Response.PREFER_SECOND
            )
        response.latency = duration_message(time.perf_counter() - start)
        return response


def main(args: list[str] | None = None) -> int:
    return spin_node(OracleNode, args)


if __name__ == "__main__":
    sys.exit(main())
