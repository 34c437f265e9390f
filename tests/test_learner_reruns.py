"""An episode whose record shows inputs from another theta version, or does not fit the episode,
is rerun, and the run still equals the core's direct simulation."""

from __future__ import annotations

import numpy as np
from rclpy.parameter import Parameter

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.learner_node import LearnerNode
from prefmpc_learner.loop.drive import run_direct
from prefmpc_learner.oracle_node import OracleNode
from prefmpc_mpc.mpc_node import MPCNode
from prefmpc_plant.model import oscillating_masses
from prefmpc_plant.plant_node import PlantNode
from ros_helpers import spin_until

SIZES = {"iterations": 1, "n_pool": 4, "n_initial": 2, "n_eval": 2, "n_controllers": 3}


class MeddledPublisher:
    """Passes /plant/episode records on, but spoils episode 1 (its first input is said to come
    from another theta version) and episode 2 (a state missing)."""

    def __init__(self, publisher) -> None:
        self.publisher = publisher

    def publish(self, msg) -> None:
        if msg.episode_id == 1:
            msg.theta_versions[0] += 1
        elif msg.episode_id == 2:
            msg.x = msg.x[: -int(msg.nx)]
        self.publisher.publish(msg)


def test_spoiled_episodes_are_rerun_and_the_run_is_unchanged(ros_context, executor):
    plant = PlantNode(context=ros_context)
    plant.episode_pub = MeddledPublisher(plant.episode_pub)
    learner = LearnerNode(
        context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in SIZES.items()]
    )
    for node in (plant, MPCNode(context=ros_context), OracleNode(context=ros_context), learner):
        executor.add_node(node)
    spin_until(executor, learner.done.done, timeout=120)
    summary = learner.done.result()

    assert summary["counts"]["reruns"] == 2
    direct = run_direct(ALConfig.flat(**SIZES, strategies=("pool",)), oscillating_masses())["pool"]
    assert [h["pair_ids"] for h in summary["history"]] == [list(h.pair_ids) for h in direct.history]
    for name in "QRP":
        np.testing.assert_array_equal(summary["theta"][name], getattr(direct.final.theta, name))
