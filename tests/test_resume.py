"""`prefmpc run --resume OUT`: a run whose learner died goes on from its durable labels, asks
none of them again, and ends with the uninterrupted run's final theta, bit for bit."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from prefmpc_bringup.cli import main

SIZES = ["--iterations", "2", "--pool-size", "12", "--initial-size", "5", "--eval-states", "3",
         "--controllers", "4"]  # fmt: skip


def _labels(out) -> list[dict]:
    return [json.loads(line) for line in (out / "labels.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def whole_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    assert main(["run", "--out", str(out), "--no-record", *SIZES]) == 0
    return out


def test_a_resumed_run_reuses_the_labels_and_ends_as_the_whole_run(whole_run, tmp_path, capsys):
    labels = _labels(whole_run)
    kept = len(labels) // 2
    # what a learner killed after `kept` labels leaves: its options and its durable labels
    died = tmp_path / "died"
    died.mkdir()
    shutil.copy(whole_run / "run.json", died / "run.json")
    lines = (whole_run / "labels.jsonl").read_text().splitlines(keepends=True)
    (died / "labels.jsonl").write_text("".join(lines[:kept]))
    capsys.readouterr()

    assert main(["run", "--resume", str(died)]) == 0
    assert f"{kept} labels reused from the interrupted run" in capsys.readouterr().out
    whole = json.loads((whole_run / "summary.json").read_text())
    resumed = json.loads((died / "summary.json").read_text())
    for name in "QRP":
        np.testing.assert_array_equal(resumed["theta"][name], whole["theta"][name])
    assert [h["pair_ids"] for h in resumed["history"]] == [h["pair_ids"] for h in whole["history"]]
    assert resumed["counts"]["reused_labels"] == kept
    # the labeller was asked only the rest, each once; the labels file is whole again
    assert resumed["counts"]["queries"] == len(labels) - kept
    assert resumed["counts"]["labels"] == len(labels) - kept
    fields = ("query_id", "pair_id", "first", "second", "label")
    assert [[r[f] for f in fields] for r in _labels(died)] == [
        [r[f] for f in fields] for r in labels
    ]


def test_resume_refuses_what_it_cannot_continue(whole_run, tmp_path, capsys):
    with pytest.raises(SystemExit, match="has finished"):
        main(["run", "--resume", str(whole_run)])
    with pytest.raises(SystemExit, match="nothing to resume"):
        main(["run", "--resume", str(tmp_path)])
    # labels of another run (other pairs under the same ids) stop the run with the reason
    other = tmp_path / "other"
    other.mkdir()
    options = json.loads((whole_run / "run.json").read_text())
    (other / "run.json").write_text(json.dumps(options))
    record = {**_labels(whole_run)[0], "first": ["c0_9", "pool/99"]}
    (other / "labels.jsonl").write_text(json.dumps(record) + "\n")
    capsys.readouterr()
    assert main(["run", "--resume", str(other)]) == 1
    err = capsys.readouterr().err
    assert "not the same run" in err
    assert f"continue it with: prefmpc run --resume {other}" in err
