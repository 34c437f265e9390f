"""Tests of prefmpc_learner.experiment.compare: paired differences across two experiments."""

import argparse
import json

import pytest

from prefmpc_learner.experiment import cli as experiment_cli
from prefmpc_learner.experiment.compare import main, paired_difference

TINY = [
    "--seeds", "0-2", "--iterations", "2", "--pool-size", "20", "--initial-size", "6",
    "--eval-states", "3", "--test-states", "10", "--controllers", "5", "--recipes", "prefmpc",
    "--strategies", "random,pool", "--no-progress", "--jobs", "1",
]  # fmt: skip


def _experiment(out, *extra):
    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    assert experiment_cli.main(parser.parse_args([*TINY, *extra, "--out", str(out)])) == 0
    return json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def docs(tmp_path_factory):
    a = _experiment(tmp_path_factory.mktemp("a"))
    b = _experiment(tmp_path_factory.mktemp("b"), "--acquisition", "ud")
    return a, b


def test_the_same_run_in_two_experiments_differs_by_nothing(docs):
    a, b = docs
    # random sampling does not depend on the pool score: the same picks, the same theta
    d = paired_difference(a, "prefmpc/random", b, "prefmpc/random")
    assert d["mean_settling"]["n"] == 3
    assert d["mean_settling"]["mean"] == 0.0
    assert d["max_settling"]["ci95"] == 0.0


def test_a_difference_is_per_seed_and_matches_the_experiments_own(docs):
    a, _ = docs
    own = a["summary"]["paired_vs_random"]["prefmpc/pool"]["test_mean_settling"]
    d = paired_difference(a, "prefmpc/pool", a, "prefmpc/random")["mean_settling"]
    assert d["mean"] == pytest.approx(own["mean"], abs=1e-12)
    assert d["ci95"] == pytest.approx(own["ci95"], abs=1e-12)


def test_other_problems_are_refused_and_the_command_reports(docs, tmp_path, capsys):
    a, b = docs
    other = json.loads(json.dumps(b))
    other["config"]["al"]["n_pool"] = 21
    with pytest.raises(ValueError, match="problems differ"):
        paired_difference(a, "prefmpc/pool", other, "prefmpc/pool")
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    assert main([str(pa), "prefmpc/pool", str(pb), "prefmpc/pool"]) == 0
    assert "prefmpc/pool" in capsys.readouterr().out
    assert main([str(pa), "prefmpc/nope", str(pb), "prefmpc/pool"]) == 2
    with pytest.raises(SystemExit):
        main([str(pa), "prefmpc/pool", str(pb)])
