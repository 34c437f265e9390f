"""The report rebuilt from the recording alone equals the learner's summary.json."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from prefmpc_analysis.report import summarize, write_report
from prefmpc_analysis.tables import load


@pytest.fixture(scope="module")
def report(run_dir):
    return summarize(load(run_dir / "bag"))


def test_history_equals_summary_json(report, summary):
    assert report["truncated"] is False
    assert report["strategy"] == summary["strategy"]
    assert len(report["history"]) == len(summary["history"]) == summary["config"]["iterations"] + 1
    for mine, theirs in zip(report["history"], summary["history"], strict=True):
        assert mine["iteration"] == theirs["iteration"]
        assert mine["controller_id"] == theirs["controller_id"]
        assert mine["n_labels"] == theirs["n_labels"]
        assert mine["eval_settling"] == theirs["eval_settling"]
        assert mine["eval_max_u"] == theirs["eval_max_u"]
    # The loss travels only on /learner/status; every recorded one equals the summary's.
    losses = [
        (h["loss"], t["loss"]) for h, t in zip(report["history"], summary["history"], strict=True)
    ]
    recorded = [(mine, theirs) for mine, theirs in losses if mine is not None]
    assert len(recorded) >= len(losses) - 1
    assert all(mine == theirs for mine, theirs in recorded)
    assert len(report["missing"]) == len(losses) - len(recorded)


def test_labels_missing_from_the_bag_are_named(run_dir, summary):
    """Compare calls answered while nothing recorded (a recorder restarting) leave the learner's
    label count above the bag's: the report says how many."""
    tables = load(run_dir / "bag")
    cut = summarize(dataclasses.replace(tables, queries=tables.queries.iloc[:-2]))
    assert cut["counts"]["labels"] == summary["counts"]["labels"] - 2
    n = summary["history"][-1]["n_labels"]
    expected = f"2 of the learner's {n} labels have no answered Compare call in the bag"
    assert expected in cut["missing"]


def test_metrics_and_counts_equal_summary_json(report, summary):
    for key in ("iteration", "n_labels", "eval_settling", "eval_max_settling", "eval_max_u"):
        assert report["metrics"][key] == summary["metrics"][key], key
    assert math.isclose(
        report["metrics"]["eval_mean_settling"], summary["metrics"]["eval_mean_settling"]
    )
    # a resumed run's reused labels and replayed withdrawals were never sent, so no recording
    # of it can show them
    replayed = ("reused_labels", "replayed_withdrawals")
    counts = {k: v for k, v in summary["counts"].items() if k not in replayed}
    assert report["counts"] == counts
    assert summary["counts"]["reused_labels"] == 0
    assert report["theta_versions"] == summary["theta_versions"]


def test_tables_hold_every_query_episode_and_theta(run_dir, summary):
    tables = load(run_dir / "bag")
    labels = [json.loads(line) for line in (run_dir / "labels.jsonl").read_text().splitlines()]
    assert tables.queries.query_id.tolist() == [label["query_id"] for label in labels]
    assert tables.queries.label.tolist() == [label["label"] for label in labels]
    assert tables.queries.answered_by.tolist() == [label["answered_by"] for label in labels]
    assert tables.queries.latency.tolist() == pytest.approx([label["latency"] for label in labels])
    assert tables.thetas.version.tolist() == list(range(1, summary["theta_versions"] + 1))
    used = tables.thetas[tables.thetas.first_used.notna()]
    assert (used.first_used >= used.time).all()  # a version is used only after it was published
    # the showcase: the best C^0's closed loop from an evaluation state, for the labelling page
    assert set(tables.episodes.kind) == {"pool", "evaluation", "showcase"}
    n_steps = summary["config"]["n_steps"]
    assert (tables.ticks.groupby("episode_id").size() == n_steps + 1).all()
    final = tables.thetas[tables.thetas.kind == "kept"].iloc[-1]
    assert final.Q.tolist() == summary["theta"]["Q"]


def test_write_report_files(run_dir, tmp_path, summary):
    written = write_report(load(run_dir / "bag"), tmp_path)
    assert json.loads((tmp_path / "report.json").read_text()) == written
    text = (tmp_path / "report.md").read_text()
    assert "Truncated" not in text
    assert f"{summary['counts']['labels']} labels" in text
    for name in ("settling.png", "theta.png", "labels.png", "queries.png"):
        assert (tmp_path / name).stat().st_size > 1000
