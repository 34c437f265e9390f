"""Conversion between the plant's NumPy state and prefmpc_msgs messages (the one place for it)."""

from __future__ import annotations

from builtin_interfaces.msg import Time

from prefmpc_msgs.msg import Episode, PlantState
from prefmpc_plant.episode import EpisodeRunner


def state_message(runner: EpisodeRunner, stamp: Time, msg: PlantState | None = None) -> PlantState:
    """The current state of the runner's episode; written into ``msg`` when given (a publisher
    copies a message when it publishes, so one object can carry every tick)."""
    if msg is None:
        msg = PlantState()
    msg.episode_id = runner.episode_id
    msg.step = runner.step
    msg.horizon = runner.n_steps  # the episode's length (the field's name on the wire)
    msg.header.stamp = stamp
    x = runner.x
    msg.x = x.tolist()
    msg.y = runner.plant.output(x).tolist()
    return msg


def episode_message(runner: EpisodeRunner, stamp: Time) -> Episode:
    """The record of the runner's episode so far (complete once the episode is done)."""
    msg = Episode(
        episode_id=runner.episode_id,
        purpose=runner.purpose,
        nx=runner.plant.nx,
        nu=runner.plant.nu,
        steps=runner.step,
        missed_controls=runner.missed,
    )
    msg.header.stamp = stamp
    msg.x = runner.states[: runner.step + 1].ravel().tolist()
    msg.u = runner.inputs[: runner.step].ravel().tolist()
    msg.theta_versions = runner.versions[: runner.step].tolist()
    return msg
