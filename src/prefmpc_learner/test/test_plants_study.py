"""The plants study: its C^0 and test states are the experiment's own (the best C^0's test mean
settling comes out as results.json has it), and its table pairs the runs seed by seed."""

from __future__ import annotations

import pytest

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment.config import ExperimentConfig
from prefmpc_learner.experiment.driver import run_experiment
from prefmpc_learner.studies.plants import c0_test_means, main, plant_table, taste_table


def small_experiment(out, **options):
    """A two-seed cart-pole experiment of one pool run (``options``: more ExperimentConfig)."""
    al = ALConfig.flat(iterations=1, n_pool=8, n_initial=4, n_eval=3, n_controllers=4,
                       horizon=20, n_steps=40, recipe="prefmpc")  # fmt: skip
    config = ExperimentConfig(seeds=(0, 1), recipes=("prefmpc",), strategies=("pool",),
                              n_test=12, n_curve=4, plant="cartpole", al=al, **options)  # fmt: skip
    return out, run_experiment(config, jobs=1, progress=False, out=str(out))


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    return small_experiment(tmp_path_factory.mktemp("plants_study"))


def test_the_study_rebuilds_the_experiments_c0_and_test_states(experiment):
    _, doc = experiment
    for seed in ("0", "1"):
        means = c0_test_means(doc, int(seed))
        best = doc["seeds"][seed]["best_c0"]
        index = int(best["controller_id"].removeprefix("c"))
        assert means[index] == best["final"]["test"]["mean_settling"]


def test_the_table_pairs_learned_best_and_median_by_seed(experiment):
    out, doc = experiment
    table = plant_table(out / "results.json")
    assert (table["plant"], table["seeds"], table["n_steps"]) == ("cartpole", 2, 40)
    per = table["per_seed"]
    runs = [doc["seeds"][s]["strategies"]["prefmpc/pool"]["final"]["test"] for s in ("0", "1")]
    assert per["learned"] == [run["mean_settling"] for run in runs]
    diff = [a - b for a, b in zip(per["learned"], per["median_c0"], strict=True)]
    assert table["learned_minus_median"]["mean"] == pytest.approx(sum(diff) / 2)


@pytest.fixture(scope="module")
def taste_experiment(tmp_path_factory):
    out = tmp_path_factory.mktemp("plants_taste_study")
    return small_experiment(out, oracles=("no_overshoot",), ceiling_budget=8, ceiling_states=4)


def test_the_taste_table_compares_by_the_tastes_own_scores(taste_experiment):
    out, doc = taste_experiment
    table = taste_table(out / "results.json", "no_overshoot")
    assert (table["plant"], table["run"], table["seeds"]) == (
        "cartpole",
        "prefmpc/pool@no_overshoot",
        2,
    )
    per = table["per_seed"]
    for i, seed in enumerate(("0", "1")):
        by_taste = doc["seeds"][seed]["best_c0"]["tastes"]["no_overshoot"]
        assert per["best_c0"][i] == by_taste["test_mean"]
        assert min(by_taste["c0_test_means"].values()) <= per["median_c0"][i]
        run = doc["seeds"][seed]["strategies"]["prefmpc/pool@no_overshoot"]
        assert per["learned"][i] == run["taste"]["final_test"]
    worse = sum(a > b for a, b in zip(per["learned"], per["best_c0"], strict=True))
    assert table["worse_than_best"] == worse
    means = [sum(per[k]) / 2 for k in ("best_c0", "learned", "ceiling")]
    assert table["gap_closed_of_means"] == pytest.approx(
        (means[0] - means[1]) / (means[0] - means[2])
    )


def test_the_taste_tables_print_as_markdown(taste_experiment, capsys):
    out, _ = taste_experiment
    assert main([str(out), "--oracle", "no_overshoot", "--markdown"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| plant")
    assert "gap closed (means)" in lines[0]
    assert lines[2].startswith("| cartpole | no_overshoot |")
    with pytest.raises(SystemExit):
        main([str(out), "--markdown"])
