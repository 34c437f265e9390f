"""The whole graph on real rclpy: the same run as the core, in one process or one per node, and a
recording that third-party readers decode completely and consistently."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from prefmpc_bringup.graph_run import RunSettings, run_in_process, run_in_processes
from prefmpc_bringup.typestore import rosbags_type
from prefmpc_common import names
from prefmpc_learner.config.al_config import ALConfig, FitConfig, SizesConfig
from prefmpc_learner.loop.drive import run_direct
from prefmpc_plant.model import oscillating_masses

SIZES = {"iterations": 2, "n_pool": 12, "n_initial": 5, "n_eval": 3, "n_controllers": 4}
GRAPH_TOPICS = set(names.RECORDED_TOPICS) - {
    names.PENDING_TOPIC,  # the human node's
    names.service_events(names.ANSWER_SERVICE),
    names.service_events(names.WITHDRAW_SERVICE),  # served by the learner, called by no one
}


def settings(tmp_path, strategy: str, **learner) -> RunSettings:
    return RunSettings(
        out=tmp_path, overrides={"learner": {**SIZES, "strategy": strategy, **learner}}
    )


@pytest.fixture(scope="module")
def pool_run(tmp_path_factory):
    """One recorded pool run in one process (shared by the tests that read it)."""
    out = tmp_path_factory.mktemp("pool_run")
    summary = run_in_process(settings(out, "pool"), lambda status: None)
    return out, summary


def direct(strategy: str, **options):
    config = ALConfig.flat(**SIZES, **options, strategies=(strategy,))
    return run_direct(config, oscillating_masses())[strategy]


def assert_same_run(summary: dict, result) -> None:
    """Same labels (pairs chosen, in order) and the same final theta, bit for bit."""
    assert [h["pair_ids"] for h in summary["history"]] == [list(h.pair_ids) for h in result.history]
    for name in "QRP":
        np.testing.assert_array_equal(summary["theta"][name], getattr(result.final.theta, name))
    assert summary["metrics"]["eval_settling"] == result.final.eval_settling.tolist()


def test_graph_in_one_process_equals_the_direct_simulation(pool_run):
    _, summary = pool_run
    assert_same_run(summary, direct("pool"))
    assert summary["counts"]["reruns"] == 0


@pytest.mark.parametrize(
    ("strategy", "options"),
    [
        ("pool", {"recipe": "paper"}),
        ("qs", {"recipe": "paper"}),
        ("random", {"recipe": "paper"}),
        ("qs", {}),
        ("random", {}),
        ("pool", {"recipe": "prefmpc", "acquisition": "bald"}),
        ("pool", {"recipe": "prefmpc", "acquisition": "margin", "bagging": False}),
        ("pool", {"recipe": "prefmpc", "acquisition": "ud"}),
        ("qs", {"recipe": "prefmpc", "qs_x0": "farthest"}),
        ("pool", {"acquisition": "decision"}),
        ("qs", {"qs_x0": "decision"}),
        ("pool", {"label_model": "none"}),
        ("qs", {"label_model": "none"}),
        ("pool", {"label_model": "profile", "policy": "fit"}),
        ("pool", {"final_check": 2}),
        ("qs", {"final_check": 3, "recipe": "paper"}),
        ("glisp", {}),
        ("prefbo", {}),
    ],
)
def test_every_recipe_and_strategy_through_the_graph_equals_the_direct_simulation(
    tmp_path, strategy, options
):
    summary = run_in_process(settings(tmp_path, strategy, **options), lambda status: None)
    assert_same_run(summary, direct(strategy, **options))
    assert summary["config"]["recipe"] == options.get("recipe", FitConfig.recipe)
    assert all(h["stability"]["spectral_radius"] >= 0.0 for h in summary["history"])


def test_a_shared_value_reaches_every_node_and_the_summary_records_what_each_used(tmp_path):
    shared = {"horizon": 20, "eps": 0.1}
    run = settings(tmp_path, "random")
    run.overrides["/**"] = shared  # as `prefmpc run --horizon 20 --eps 0.1` gives them
    summary = run_in_process(run, lambda status: None)
    assert_same_run(summary, direct("random", **shared))  # the MPC's N, the oracle's eps
    assert (summary["config"]["horizon"], summary["config"]["eps"]) == (20, 0.1)
    used = summary["parameters"]
    assert (used["mpc"]["horizon"], used["oracle"]["eps"], used["learner"]["horizon"]) == (
        20, 0.1, 20
    )  # fmt: skip
    assert used["plant"]["n_steps"] == used["learner"]["n_steps"] == 30
    assert json.loads((tmp_path / "summary.json").read_text())["parameters"] == used


def test_graph_in_separate_processes_completes_the_same_run(tmp_path, pool_run):
    statuses = []
    summary = run_in_processes(settings(tmp_path, "pool"), statuses.append)
    assert summary["theta"] == pool_run[1]["theta"]
    assert summary["metrics"] == pool_run[1]["metrics"]
    assert [s.iteration for s in statuses if s.message == "retrained"][-1] == SIZES["iterations"]
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    labels = [json.loads(line) for line in (tmp_path / "labels.jsonl").read_text().splitlines()]
    assert len(labels) == summary["metrics"]["n_labels"]
    assert set(summary["parameters"]) == {"plant", "mpc", "oracle", "recorder", "learner"}
    assert summary["parameters"]["mpc"]["horizon"] == SizesConfig.horizon


def read_bag(folder):
    """topic -> decoded messages in log order, with rosbags' AnyReader only."""
    messages = defaultdict(list)
    with AnyReader([folder]) as reader:
        for connection, _, raw in reader.messages():
            typename = rosbags_type(connection.msgtype)
            messages[connection.topic].append(reader.deserialize(raw, typename))
    return messages


def test_the_recording_holds_every_topic_and_is_consistent(pool_run):
    out, summary = pool_run
    bag = read_bag(out / "bag")
    assert set(bag) >= GRAPH_TOPICS

    states = defaultdict(dict)
    for msg in bag["/plant/state"]:
        states[msg.episode_id][msg.step] = msg
    controls = defaultdict(dict)
    for msg in bag["/mpc/control"]:
        assert msg.step not in controls[msg.episode_id], "two controls for one state"
        controls[msg.episode_id][msg.step] = msg
    assert len(states) == summary["counts"]["episodes"]
    plant = oscillating_masses()
    for episode, steps in states.items():
        horizon = steps[0].horizon
        assert sorted(steps) == list(range(horizon + 1))
        assert sorted(controls[episode]) == list(range(horizon))
        assert len({c.theta_version for c in controls[episode].values()}) == 1
        for t in range(horizon):  # replaying (x_t, u_t) through the model gives x_{t+1}
            x_next = plant.step(steps[t].x, controls[episode][t].u)
            np.testing.assert_array_equal(x_next, steps[t + 1].x)

    # The plant's record of each episode (what the learner learns from) is what was recorded.
    records = {msg.episode_id: msg for msg in bag["/plant/episode"]}
    assert sorted(records) == sorted(states)
    for episode, record in records.items():
        horizon = record.steps
        np.testing.assert_array_equal(
            record.x.reshape(horizon + 1, -1), [states[episode][t].x for t in range(horizon + 1)]
        )
        np.testing.assert_array_equal(
            record.u.reshape(horizon, -1), [controls[episode][t].u for t in range(horizon)]
        )
        assert list(record.theta_versions) == [
            controls[episode][t].theta_version for t in range(horizon)
        ]

    versions = [msg.version for msg in bag["/mpc/theta"]]
    assert versions == sorted(versions)
    assert len(versions) == summary["theta_versions"] == len(set(versions))
    used = [c.theta_version for e in sorted(controls) for c in controls[e].values()]
    assert used == sorted(used)

    events = bag["/prefmpc/compare/_service_event"]
    responses = [e.response[0] for e in events if e.info.event_type == 2]  # RESPONSE_SENT
    requests = [e.request[0] for e in events if e.info.event_type == 1]  # REQUEST_RECEIVED
    assert len(responses) == len(requests) == summary["metrics"]["n_labels"]
    assert {r.answered_by for r in responses} == {"oracle"}
    resets = [e for e in bag["/plant/reset/_service_event"] if e.info.event_type == 1]
    assert len(resets) == summary["counts"]["episodes"]


def test_mcap_ros2_decodes_every_message_topic(pool_run):
    out, _ = pool_run
    counts = defaultdict(int)
    mcap_file = next((out / "bag").glob("*.mcap"))
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(
            topics=sorted(GRAPH_TOPICS - {t for t in GRAPH_TOPICS if t.endswith("_event")})
        ):
            assert decoded is not None
            counts[channel.topic] += 1
        channels = reader.get_summary().channels.values()
    assert all("offered_qos_profiles" in c.metadata for c in channels)
    assert counts["/plant/state"] > 0
    assert counts["/mpc/control"] > 0
