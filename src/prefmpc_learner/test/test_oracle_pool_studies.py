"""Tests of the studies on an oracle-labelled pool: prefmpc_learner.studies.pool_bound (the greedy
oracle bound of pool-based AL), prefmpc_learner.studies.search_ceiling (the policy search guided by
the oracle) and prefmpc_learner.studies.label_accuracy."""

import argparse
import json

import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment import cli as experiment_cli
from prefmpc_learner.experiment.compare import paired_difference
from prefmpc_learner.studies.label_accuracy import MODELS, held_out_scores
from prefmpc_learner.studies.label_accuracy import main as label_accuracy_main
from prefmpc_learner.studies.pool_bound import RUN, greedy_pool_bound, main
from prefmpc_learner.studies.search_ceiling import RUN as CEILING_RUN
from prefmpc_learner.studies.search_ceiling import main as ceiling_main
from prefmpc_learner.studies.search_ceiling import search_ceiling

SIZES = {"n_controllers": 5, "n_initial": 6, "n_pool": 12, "n_eval": 3}


def test_picks_are_distinct_pool_pairs_and_a_function_of_the_seed():
    config = ALConfig.flat(**SIZES, iterations=3)
    a = greedy_pool_bound(0, config, n_test=10, n_select=3)
    assert a == greedy_pool_bound(0, config, n_test=10, n_select=3)
    picks = a["chosen_pool_pairs"]
    assert len(set(picks)) == len(picks) == 3
    assert all(0 <= i < 12 for i in picks)
    assert len(a["select_curve"]) == 3


def test_same_problem_labels_and_test_states_as_the_experiment(tmp_path):
    """With no pick and no bagging, the bound's MPC is the fit on D^0, as the theta^0 of an
    experiment with policy "fit" is: the same test settling means the same problem, labels
    and test states."""
    bound = greedy_pool_bound(1, ALConfig.flat(**SIZES, iterations=0, bagging=False), n_test=10)
    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    args = [
        "--seeds", "1", "--iterations", "0", "--pool-size", "12", "--initial-size", "6",
        "--eval-states", "3", "--test-states", "10", "--controllers", "5",
        "--recipes", "prefmpc", "--strategies", "random", "--no-bagging", "--policy", "fit",
        "--no-progress", "--out", str(tmp_path),
    ]  # fmt: skip
    assert experiment_cli.main(parser.parse_args(args)) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    test = doc["seeds"]["1"]["strategies"]["prefmpc/random"]["final"]["test"]
    assert bound["final"]["test"]["mean_settling"] == test["mean_settling"]


def test_the_command_writes_an_experiment_compare_document(tmp_path, capsys):
    out = tmp_path / "bound"
    assert main(["--seeds", "0", "--iterations", "1", "--pool-size", "8", "--n-select", "3",
                 "--out", str(out)]) == 0  # fmt: skip
    doc = json.loads((out / "results.json").read_text())
    assert doc["seeds"]["0"]["strategies"][RUN]["chosen_pool_pairs"][0] in range(8)
    assert RUN in capsys.readouterr().out
    same = paired_difference(doc, RUN, doc, RUN)["mean_settling"]
    assert same["mean"] == 0.0
    assert same["n"] == 1


def test_the_label_blind_bound_scores_a_subset_by_its_worse_label():
    config = ALConfig.flat(**SIZES, iterations=2)
    blind = greedy_pool_bound(0, config, n_test=10, n_select=3, labels="worst", candidates=4)
    assert len(set(blind["chosen_pool_pairs"])) == 2
    assert blind == greedy_pool_bound(0, config, n_test=10, n_select=3, labels="worst",
                                      candidates=4)  # fmt: skip
    with pytest.raises(ValueError, match="labels must be one of"):
        greedy_pool_bound(0, config, labels="best")


def test_the_expected_label_bound_scores_between_its_two_outcomes():
    config = ALConfig.flat(**SIZES, iterations=2)
    bayes = greedy_pool_bound(0, config, n_test=10, n_select=3, labels="expected", candidates=4)
    worst = greedy_pool_bound(0, config, n_test=10, n_select=3, labels="worst", candidates=4)
    assert len(set(bayes["chosen_pool_pairs"])) == 2
    # a mean of the two outcomes is never above the worse of them, step for step
    assert bayes["select_curve"][0] <= worst["select_curve"][0]


def test_label_accuracy_scores_both_models_on_the_held_out_pairs(capsys):
    config = ALConfig.flat(**SIZES)
    scores = held_out_scores(0, 9, config)
    assert scores == held_out_scores(0, 9, config)
    assert set(scores) == set(MODELS)
    assert held_out_scores(0, 9, config, flip=0.4) != scores  # flipped given labels
    for accuracy, loss in scores.values():
        assert 0.0 <= accuracy <= 1.0
        assert loss > 0.0
    with pytest.raises(ValueError, match="label"):
        held_out_scores(0, 3, config)  # fewer labels than D^0


def test_label_accuracy_prints_a_row_per_model_and_label_count(capsys):
    assert label_accuracy_main(["--seeds", "0", "--labels", "25"]) == 0
    out = capsys.readouterr().out
    assert "| paper    | 25       | cost fit" in out
    assert "| paper    | 25       | label model" in out


def test_label_accuracy_of_a_taste_reads_that_taste_s_answers():
    config = ALConfig.flat(**SIZES)
    paper = held_out_scores(0, 9, config)
    heavy = held_out_scores(0, 9, config, oracle="input_heavy")
    assert heavy == held_out_scores(0, 9, config, oracle="input_heavy")
    assert heavy != paper


def test_the_search_ceiling_never_selects_worse_than_its_start_and_is_deterministic():
    config = ALConfig.flat(**SIZES, policy="fit", search_rounds=2, search_population=4)
    a = search_ceiling(0, config, n_test=10, n_select=6)
    assert a == search_ceiling(0, config, n_test=10, n_select=6)
    assert a["candidates"] == 1 + 2 * 4
    assert a["final"]["test"]["unsettled"] == 0
    # the start is the search's first candidate: it is scored on the same states
    start_only = search_ceiling(0, ALConfig.flat(**SIZES, policy="fit", search_rounds=0), n_test=10,
                                n_select=6)  # fmt: skip
    assert start_only["final"] == start_only["start"]
    assert a["select_mean_settling"] <= start_only["select_mean_settling"]


def test_the_search_ceiling_command_writes_an_experiment_compare_document(tmp_path):
    out = tmp_path / "ceiling"
    assert ceiling_main(["--seeds", "0", "--rounds", "1", "--population", "4",
                         "--n-select", "4", "--out", str(out)]) == 0  # fmt: skip
    doc = json.loads((out / "results.json").read_text())
    assert doc["config"]["al"]["search_population"] == 4
    same = paired_difference(doc, CEILING_RUN, doc, CEILING_RUN)["mean_settling"]
    assert same["mean"] == 0.0


def _fit_on(oracle, label_model, n=40):
    import numpy as np

    from prefmpc_learner.fit.prefmpc_fit import fit_prefmpc
    from prefmpc_learner.studies.oracle_pool import oracle_pool

    data = oracle_pool(0, ALConfig.flat(**{**SIZES, "n_pool": n - 6}), n_test=0, oracle=oracle)
    config = data.config.replace(label_model=label_model, policy="fit").fit
    return fit_prefmpc(config, data.f_first[:n], data.f_second[:n], data.y[:n], data.problem.A,
                       data.problem.B, layout=data.layout, rng=np.random.default_rng(0),
                       profiles=data.g[:n])  # fmt: skip


def test_either_takes_the_cost_where_a_quadratic_taste_answers_and_the_profile_otherwise():
    heavy = _fit_on("input_heavy", "either")
    assert heavy.fit["answers_model"] == "cost"
    assert heavy.label_model is None
    cv = heavy.fit["answers_model_cv_loglik"]
    assert cv["cost"] > cv["profile"]
    assert heavy.theta == _fit_on("input_heavy", "none").theta  # the labels alone decide
    assert _fit_on("input_heavy", "either", n=10).fit["answers_model"] == "profile"  # too few
    paper = _fit_on("paper", "either")
    assert paper.fit["answers_model"] == "profile"
    assert paper.label_model is not None
    assert paper.theta == _fit_on("paper", "monotone").theta  # the monotone model, unchanged
