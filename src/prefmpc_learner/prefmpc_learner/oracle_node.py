"""The oracle node: an automatic labeller serving /prefmpc/compare.

Who answers is the parameter ``labeller``: a name of `registries.LABELLERS` (default "paper",
the paper's Pi_kappa: the shorter settling time wins, ties broken by the smaller max |u|_inf)
or an import path ``package.module:factory``, with its options in ``labeller_options`` (a YAML
mapping). The person model of a scored taste (off by default, seeded by ``seed``): Bradley-Terry
rationality ``beta`` per just noticeable difference of the taste, ``flip_prob``, ``tie_band``,
``near_tie``. A malformed request, and a labeller that raises, answers no label or does not
answer within ``labeller_timeout``, is answered SKIPPED with the reason in ``comment``; the node
keeps serving.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.service_introspection import ServiceIntrospectionState

from prefmpc_common import names, qos
from prefmpc_common.messages import duration_message
from prefmpc_common.node import GraphNode
from prefmpc_common.spin import spin_node
from prefmpc_learner.labellers.build import make_labeller
from prefmpc_learner.labellers.calls import DEFAULT_TIMEOUT, GuardedLabeller, LabellerError
from prefmpc_learner.labellers.protocol import FIRST, SECOND, LabellerContext
from prefmpc_learner.messages import (
    MalformedMessageError,
    description_message,
    trajectory_from_message,
)
from prefmpc_learner.metrics import EPS
from prefmpc_learner.registries import LABELLERS
from prefmpc_msgs.msg import LabellerDescription
from prefmpc_msgs.srv import Compare
from prefmpc_plant.model import PLANT_SETTINGS, PlantConfig

ANSWERS = {FIRST: Compare.Response.PREFER_FIRST, SECOND: Compare.Response.PREFER_SECOND}
"""The response of a label (a tie, 0.5, is TIE)."""


def _descriptor(text: str, low: float | None = None, high: float | None = None):
    ranges = [] if low is None else [FloatingPointRange(from_value=low, to_value=high)]
    return ParameterDescriptor(description=text, read_only=True, floating_point_range=ranges)


class OracleNode(GraphNode):
    """Answers preference queries at once with an automatic labeller."""

    def __init__(self, **kwargs) -> None:
        super().__init__("oracle", **kwargs)
        plant = self.declare_dataclass(PlantConfig, PLANT_SETTINGS).plant()
        eps = self.declare_parameter(
            "eps", EPS, _descriptor("settling band |y| <= eps [output units]", 0.0, 1e9)
        ).value
        steps = ParameterDescriptor(
            description="steps N of a run (an episode)",
            read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=10**6, step=1)],
        )
        n_steps = self.declare_parameter("n_steps", 30, steps).value
        labeller = self.declare(
            "labeller", "paper", f"who answers: {LABELLERS.help()}; or package.module:factory"
        )
        options_text = self.declare(
            "labeller_options", "{}", "the labeller's options, a YAML mapping, e.g. {output: y2}"
        )
        beta = self.declare_parameter(
            "beta", 0.0, _descriptor("Bradley-Terry rationality [1/JND]; 0 = off", 0.0, 1e9)
        ).value
        flip = self.declare_parameter(
            "flip_prob", 0.0, _descriptor("probability of flipping a label", 0.0, 1.0)
        ).value
        tie_band = self.declare_parameter(
            "tie_band", 0.0, _descriptor("scores this many JNDs apart count as equal", 0.0, 1e9)
        ).value
        near_tie = self.declare_parameter(
            "near_tie", 0.0, _descriptor("a coin decides scores this many JNDs apart", 0.0, 1e9)
        ).value
        timeout = self.declare_parameter(
            "labeller_timeout",
            DEFAULT_TIMEOUT,
            _descriptor("seconds the labeller may take per answer; 0 = no limit", 0.0, 1e9),
        ).value
        seed = self.declare("seed", 0, "seed of the person model's answers")
        self.sizes = (plant.nx, plant.nu)
        options = yaml.safe_load(options_text) or {}
        if not isinstance(options, dict):
            raise ValueError(f"labeller_options must be a YAML mapping, got {options_text!r}")
        noise = {"beta": beta, "flip_prob": flip, "tie_band": tie_band, "near_tie": near_tie}
        options.update({k: v for k, v in noise.items() if v})
        context = LabellerContext(plant, eps, n_steps, np.random.default_rng(seed), options)
        built = make_labeller(labeller, context)
        self.labeller = GuardedLabeller(built, labeller, timeout)
        noisy = " (noisy)" if getattr(built, "noisy", False) else ""
        kind = "oracle" if labeller == "paper" else f"oracle:{labeller}"
        self.answered_by = f"{kind}:noisy" if noisy else kind
        self.get_logger().info(f"labeller {labeller}{noisy}: {built.describe().get('summary')}")
        self.service = self.create_service(Compare, names.COMPARE_SERVICE, self.on_compare)
        self.service.configure_introspection(
            self.get_clock(), qos.EVENT_QOS, ServiceIntrospectionState.CONTENTS
        )
        # its description, latched for a page that draws its band and for the recording
        self.description_pub = self.create_publisher(
            LabellerDescription, names.LABELLER_TOPIC, qos.LATCHED_QOS
        )
        description = description_message(built.describe())
        description.header.stamp = self.get_clock().now().to_msg()
        self.description_pub.publish(description)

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
            label = self.labeller.ask(first, second, f"query {request.query_id!r}")
        except MalformedMessageError as exc:
            self.get_logger().error(f"query {request.query_id!r} refused: {exc}")
            response.preferred = Compare.Response.SKIPPED
            response.comment = f"rejected: {exc}"
        except LabellerError as exc:
            self.get_logger().error(str(exc))
            response.preferred = Compare.Response.SKIPPED
            response.comment = f"labeller failed: {exc}"
        else:
            response.preferred = ANSWERS.get(label, Compare.Response.TIE)
        response.latency = duration_message(time.perf_counter() - start)
        return response


def main(args: list[str] | None = None) -> int:
    return spin_node(OracleNode, args)


if __name__ == "__main__":
    sys.exit(main())
