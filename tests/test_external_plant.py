"""A plant behind ROS: a separate rclpy process written from docs/plants.md alone
(`tests/external_plant.py`, which imports none of prefmpc's plant code) is the plant of a whole
`prefmpc run --external-plant`; and when it stops publishing, the run stops cleanly with every
label kept, and `--resume` finishes it as an uninterrupted run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.loop.drive import run_direct
from prefmpc_plant.registry import plant_by_name

HERE = Path(__file__).resolve().parent
SIZES = {"iterations": 2, "n_pool": 12, "n_initial": 5, "n_eval": 3, "n_controllers": 4}
FLAGS = ["--iterations", "2", "--pool-size", "12", "--initial-size", "5", "--eval-states", "3",
         "--controllers", "4", "--strategy", "pool"]  # fmt: skip


def external_plant(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(HERE / "external_plant.py"), "--lifetime", "300", *args],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
    )  # fmt: skip


def prefmpc_run(out: Path, *args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "prefmpc_bringup.cli", "run", "--external-plant",
               "--plant", "double_integrator", "--out", str(out), *args]  # fmt: skip
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def stopped(process: subprocess.Popen) -> None:
    process.terminate()
    process.wait(timeout=20)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One whole run with the external plant as the plant."""
    out = tmp_path_factory.mktemp("external") / "run"
    plant = external_plant()
    try:
        done = prefmpc_run(out, *FLAGS)
    finally:
        stopped(plant)
    assert done.returncode == 0, done.stdout + done.stderr
    return out, json.loads((out / "summary.json").read_text())


def test_a_separate_process_is_the_plant_of_a_whole_run(full_run):
    out, summary = full_run
    assert "plant" not in summary["parameters"]  # no plant node of prefmpc's ran
    assert summary["counts"]["reruns"] == 0
    config = ALConfig.flat(**SIZES, strategies=("pool",))
    direct = run_direct(config, plant_by_name("double_integrator"))["pool"]
    # the same labels in the same order and the same final MPC as the core's own simulation
    assert [h["pair_ids"] for h in summary["history"]] == [list(h.pair_ids) for h in direct.history]
    for name in "QRP":
        np.testing.assert_allclose(summary["theta"][name], getattr(direct.final.theta, name),
                                   rtol=1e-6, atol=1e-9)  # fmt: skip
    labels = (out / "labels.jsonl").read_text().splitlines()
    assert len(labels) == summary["metrics"]["n_labels"] == SIZES["n_initial"] + 2
    assert (out / "bag" / "metadata.yaml").is_file()


def test_a_plant_that_stops_publishing_stops_the_run_with_its_labels(full_run, tmp_path):
    """The plant goes silent before the last episode (the final theta's evaluation, after the
    last label): the learner's reruns time out, the run stops with the reason and every label
    on disk; resumed with the plant back, it ends as the uninterrupted run."""
    _, summary = full_run
    out = tmp_path / "run"
    plant = external_plant("--stop-after", str(summary["counts"]["episodes"] - 1))
    timeouts = ["--set", "learner.episode_timeout=2.0", "--set", "learner.max_attempts=2"]
    try:
        failed = prefmpc_run(out, *FLAGS, *timeouts)
    finally:
        stopped(plant)
    assert failed.returncode == 1
    assert "no clean episode in 2 attempts" in failed.stdout + failed.stderr
    assert "continue it with: prefmpc run --resume" in failed.stderr
    labels = [json.loads(line) for line in (out / "labels.jsonl").read_text().splitlines()]
    assert len(labels) == summary["metrics"]["n_labels"]  # every label given is kept
    assert not (out / "summary.json").exists()

    plant = external_plant()
    try:
        resumed = prefmpc_run(out, "--resume", str(out))
    finally:
        stopped(plant)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    again = json.loads((out / "summary.json").read_text())
    assert again["theta"] == summary["theta"]
    assert again["counts"]["reused_labels"] == len(labels)
