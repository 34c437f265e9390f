"""Every plant through the whole graph: a MuJoCo plant (the nonlinear model in the plant node,
its linearization in the MPC) and a user's plant by import path give the core's own run, bit
for bit; the recording holds the run and the report rebuilds it."""

from __future__ import annotations

import numpy as np
import pytest

from prefmpc_analysis.report import summarize, write_report
from prefmpc_analysis.tables import load
from prefmpc_bringup.graph_run import RunSettings, run_in_process
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.loop.drive import run_direct
from prefmpc_plant.registry import plant_by_name

SIZES = {"iterations": 2, "n_pool": 8, "n_initial": 4, "n_eval": 3, "n_controllers": 4}


@pytest.mark.parametrize(
    ("plant", "shared"),
    [
        ("cartpole", {"horizon": 20, "n_steps": 40}),
        ("plant_plugins:cart_with_drag", {}),
    ],
)
def test_a_plant_runs_the_graph_as_the_core_runs_it(tmp_path, plant, shared):
    settings = RunSettings(
        out=tmp_path,
        overrides={"/**": {"model": plant, **shared}, "learner": {**SIZES, "strategy": "pool"}},
    )
    summary = run_in_process(settings, lambda status: None)
    config = ALConfig.flat(**SIZES, **shared, strategies=("pool",))
    direct = run_direct(config, plant_by_name(plant))["pool"]
    assert [h["pair_ids"] for h in summary["history"]] == [list(h.pair_ids) for h in direct.history]
    for name in "QRP":
        np.testing.assert_array_equal(summary["theta"][name], getattr(direct.final.theta, name))
    assert summary["metrics"]["eval_settling"] == direct.final.eval_settling.tolist()
    assert summary["counts"]["reruns"] == 0
    assert {summary["parameters"][n]["model"] for n in ("plant", "mpc", "oracle", "learner")} == {
        plant
    }
    report = summarize(load(tmp_path / "bag"))
    assert report["metrics"]["eval_settling"] == summary["metrics"]["eval_settling"]
    assert report["counts"]["labels"] == summary["counts"]["labels"]
    written = write_report(load(tmp_path / "bag"), tmp_path / "report")
    assert written["metrics"]["n_labels"] == summary["metrics"]["n_labels"]
    assert (tmp_path / "report" / "queries.png").is_file()
