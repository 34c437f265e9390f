"""Tests of the taste measure: each run scored by its own taste, the gap closed to the ceiling,
the answers to a share of the gap, end to end on a tiny experiment."""

import argparse
import json

import numpy as np
import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment import cli as experiment_cli
from prefmpc_learner.experiment.taste_measure import (
    TasteScorer,
    exact_tastes,
    gap_closed,
    taste_ceilings,
)
from prefmpc_learner.experiment.taste_stats import _answers_to
from prefmpc_learner.loop.problem import random_diagonal_theta
from prefmpc_plant.model import oscillating_masses


def test_gap_closed_is_zero_at_the_best_c0_and_one_at_the_ceiling():
    assert gap_closed(8.0, 8.0, 4.0) == 0.0
    assert gap_closed(4.0, 8.0, 4.0) == 1.0
    assert gap_closed(6.0, 8.0, 4.0) == 0.5
    assert gap_closed(10.0, 8.0, 4.0) == -0.5  # worse than the best C^0
    assert gap_closed(5.0, 4.0, 4.0) is None  # no gap to close


def test_answers_to_a_share_count_the_first_entry_that_reaches_it():
    assert _answers_to([4, 5, 6, 7], [0.1, None, 0.6, 0.4], 0.5) == 6
    assert _answers_to([4, 5], [0.1, 0.2], 0.5) is None


def test_the_scorer_scores_with_the_exact_taste_whatever_the_answers_noise():
    plant = oscillating_masses()
    al = ALConfig()
    noisy = exact_tastes(("paper", "output_settling"), plant, al,
                         {"output_settling": {"flip_prob": 0.3}})  # fmt: skip
    assert set(noisy) == {"paper", "output_settling"}
    assert not noisy["output_settling"].noisy  # the yardstick drops the person model
    theta = random_diagonal_theta(6, 2, np.random.default_rng(0))
    x0s = plant.sample_x0(np.random.default_rng(1), 5)
    scores = TasteScorer(plant, 30, 30, noisy)(theta, x0s)
    from prefmpc_learner.trajectory import simulate_batch

    runs = simulate_batch(plant, theta, x0s, 30, horizon=30).trajectories
    np.testing.assert_allclose(scores["paper"], noisy["paper"].score(runs))
    assert scores["output_settling"].shape == (5,)


def test_a_ceiling_is_found_once_and_read_back_from_its_cache(tmp_path):
    plant = oscillating_masses()
    tastes = exact_tastes(("smooth_input",), plant, ALConfig(), {})
    kw = dict(budget=6, n_train=4, horizon=30, n_steps=30, cache=tmp_path)
    first = taste_ceilings("oscillating_masses", tastes, {}, **kw)
    assert len(list(tmp_path.iterdir())) == 1
    again = taste_ceilings("oscillating_masses", tastes, {}, **kw)
    assert again["smooth_input"]["theta"].to_dict() == first["smooth_input"]["theta"].to_dict()
    assert again["smooth_input"]["train_score"] == first["smooth_input"]["train_score"]
    other = taste_ceilings("oscillating_masses", tastes, {}, **{**kw, "budget": 7})
    assert len(list(tmp_path.iterdir())) == 2  # other settings, another search
    assert other["smooth_input"]["evaluations"] == 7


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    out = tmp_path_factory.mktemp("tastes")
    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    args = ["--seeds", "0-1", "--recipes", "prefmpc", "--strategies", "random,qs",
            "--oracle", "paper,smooth_input", "--initial-size", "4", "--iterations", "6",
            "--pool-size", "20", "--eval-states", "3", "--test-states", "12",
            "--curve-states", "6", "--search-rounds", "1", "--search-population", "4",
            "--search-states", "8", "--ceiling-budget", "6", "--ceiling-states", "4",
            "--no-progress", "--jobs", "1", "--out", str(out)]  # fmt: skip
    assert experiment_cli.main(parser.parse_args(args)) == 0
    return json.loads((out / "results.json").read_text()), out


def test_every_run_is_measured_by_its_own_taste_against_its_best_c0_and_ceiling(doc):
    results, out = doc
    assert set(results["ceilings"]) == {"paper", "smooth_input"}
    for seed in results["seeds"].values():
        assert set(seed["ceilings"]) == {"paper", "smooth_input"}
        best = seed["best_c0"]["tastes"]["smooth_input"]
        means = best["c0_test_means"]
        # the best C^0 is chosen on the evaluation states, so it need not be the test's best
        assert best["test_mean"] == means[best["controller_id"]]
        run = seed["strategies"]["prefmpc/qs@smooth_input"]
        assert len(run["taste"]["curve"]) == len(run["history"])
        assert run["taste"]["marks"]["10"] == run["taste"]["final_test"]  # 4 + 6 answers
    summary = results["summary"]["tastes"]["runs"]["prefmpc/qs@smooth_input"]
    seeds = list(results["seeds"].values())
    gaps = [gap_closed(s["strategies"]["prefmpc/qs@smooth_input"]["taste"]["final_test"],
                       s["best_c0"]["tastes"]["smooth_input"]["test_mean"],
                       s["ceilings"]["smooth_input"]["test_mean"]) for s in seeds]  # fmt: skip
    assert summary["gap_final"]["mean"] == pytest.approx(
        np.mean([g for g in gaps if g is not None])
    )
    assert "answers_vs_random" in summary
    tables = (out / "tables.md").read_text()
    assert "## Gap closed, by the person's own taste" in tables
    assert "## Answers to 50% and 90% of the gap" in tables
    assert (out / "fig4_gap_vs_answers.png").stat().st_size > 0
