"""Labellers in the drivers: run_direct by name, path or object; a failing one stops its run
with a clear error and loses no answer, in run_direct and in the experiment."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from labeller_helpers import FirstFails
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment import cli as experiment_cli
from prefmpc_learner.experiment.config import ExperimentConfig
from prefmpc_learner.labellers.calls import LabellerError
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.loop.drive import BatchSimulator, run_direct
from prefmpc_plant.model import oscillating_masses

SMALL = ALConfig.flat(n_controllers=4, n_initial=6, n_pool=8, n_eval=3, iterations=2, horizon=8,
                      n_steps=10, adam_steps=50, lbfgs_maxiter=50, recipe="paper",
                      strategies=("random", "pool"))  # fmt: skip
PLANT = oscillating_masses()


def _final(results):
    return {s: r.final.theta.to_dict() for s, r in results.items()}


def test_run_direct_takes_a_name_an_object_and_the_default_alike():
    sim = BatchSimulator(PLANT, 8)
    by_default = run_direct(SMALL, PLANT, simulator=sim)
    by_name = run_direct(SMALL, PLANT, simulator=sim, oracle="paper")
    by_object = run_direct(SMALL, PLANT, simulator=sim, oracle=PreferenceFunction(PLANT.C))
    assert _final(by_default) == _final(by_name) == _final(by_object)
    other = run_direct(SMALL, PLANT, simulator=sim, oracle="itae")
    assert set(other) == {"random", "pool"}
    with pytest.raises(ValueError, match="unknown option"):
        run_direct(SMALL, PLANT, simulator=sim, oracle="itae", oracle_options={"output": 1})


def test_a_failing_labeller_stops_run_direct_and_keeps_every_answer():
    sim = BatchSimulator(PLANT, 8)
    # the pool run asks 6 + 2 labels; the 7th fails (raises)
    options = {"failure": "raise", "at": 7}
    with pytest.raises(LabellerError) as caught:
        run_direct(SMALL.replace(strategies=("pool",)), PLANT, simulator=sim,
                   oracle="labeller_helpers:first_fails", oracle_options=options)  # fmt: skip
    error = caught.value
    assert str(error).startswith("labeller 'labeller_helpers:first_fails' on pair ")
    assert "of pool: raised RuntimeError: the user's code broke" in str(error)
    assert len(error.partial.labels) == 6
    assert set(error.partial.labels.values()) == {1.0}
    # a strategy that finished before is kept (one labeller object for both: random asks 8)
    with pytest.raises(LabellerError) as caught:
        run_direct(SMALL, PLANT, simulator=sim, oracle=FirstFails("none", 1.0, at=9))
    assert list(caught.value.finished) == ["random"]
    assert "of pool: returned None, not a label" in str(caught.value)


def test_the_oracles_are_a_sweep_axis_named_after_the_paper():
    config = ExperimentConfig(seeds=(0,), recipes=("prefmpc",), strategies=("random", "glisp"),
                              flip_probs=(0.0, 0.1), oracles=("paper", "itae"))  # fmt: skip
    assert [r.name for r in config.runs()] == [
        "prefmpc/random", "glisp", "prefmpc/random@itae", "glisp@itae",
        "prefmpc/random@flip0.1", "glisp@flip0.1", "prefmpc/random@itae@flip0.1",
        "glisp@itae@flip0.1",
    ]  # fmt: skip
    assert {r.oracle for r in config.runs()} == {"paper", "itae"}
    with pytest.raises(ValueError, match="bad oracles"):
        ExperimentConfig(oracles=("nobody",))
    with pytest.raises(ValueError, match="not among the oracles"):
        ExperimentConfig(oracle_options={"itae": {}})


TINY = ["--seeds", "0", "--iterations", "1", "--pool-size", "6", "--initial-size", "4",
        "--eval-states", "2", "--test-states", "4", "--curve-states", "2", "--controllers", "3",
        "--horizon", "8", "--steps", "10", "--recipes", "paper", "--strategies", "random",
        "--adam-steps", "20", "--lbfgs-maxiter", "20", "--no-progress", "--jobs", "1"]  # fmt: skip


def _run(args):
    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    return experiment_cli.main(parser.parse_args(args))


def test_an_oracle_that_fails_stops_its_run_and_the_others_stay(tmp_path, capsys):
    options = "{labeller_helpers:first_fails: {failure: two, at: 3}}"
    code = _run([*TINY, "--oracle", "paper,labeller_helpers:first_fails,input_heavy",
                 "--oracle-options", options, "--out", str(tmp_path)])  # fmt: skip
    assert code == 1
    assert (
        "run paper/random@labeller_helpers:first_fails of seed 0 stopped" in capsys.readouterr().err
    )
    doc = json.loads((tmp_path / "results.json").read_text())
    runs = doc["seeds"]["0"]["strategies"]
    failed = runs["paper/random@labeller_helpers:first_fails"]
    assert "returned 2, not a label" in failed["error"]
    assert [a["label"] for a in failed["answered"]] == [1.0, 1.0]
    assert runs["paper/random"]["oracle"] == "paper"
    assert runs["paper/random@input_heavy"]["oracle"] == "input_heavy"
    assert "final" in runs["paper/random@input_heavy"]
    assert doc["config"]["oracles"] == ["paper", "labeller_helpers:first_fails", "input_heavy"]
    tables = (tmp_path / "tables.md").read_text()
    assert "## Runs stopped by their oracle" in tables
    assert "| paper/random@input_heavy | input_heavy |" in tables.replace("  ", " ")


def test_a_bad_oracle_is_refused_before_any_seed_runs(tmp_path, capsys):
    assert _run([*TINY, "--oracle", "itae", "--oracle-options", "{itae: {output: 1}}",
                 "--out", str(tmp_path)]) == 2  # fmt: skip
    assert "unknown option(s) ['output']" in capsys.readouterr().err
    assert not (tmp_path / "results.json").exists()


def test_the_default_oracle_is_seeded_as_before():
    """The paper's rule without noise draws nothing: the generator it gets changes nothing."""
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    oracle = PreferenceFunction(PLANT.C, rng=rng)
    assert not oracle.noisy
    assert rng.bit_generator.state == state
