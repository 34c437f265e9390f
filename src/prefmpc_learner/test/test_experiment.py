"""Tests of prefmpc_learner.experiment.driver (the experiment CLI, end to end on a tiny config);
the sweep's store, kills and failures: test_sweeps."""

import argparse
import json
import math

import numpy as np
import pytest
from scipy.stats import t

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment import cli as experiment_cli
from prefmpc_learner.experiment import config as ex
from prefmpc_learner.experiment.intervals import ci95
from prefmpc_learner.experiment.seed import run_seed
from prefmpc_learner.experiment.stats import compare_to_full
from prefmpc_learner.loop.drive import BatchSimulator, run_direct
from prefmpc_plant.model import oscillating_masses

TINY = [
    "--seeds", "0-1", "--iterations", "2", "--pool-size", "20", "--initial-size", "6",
    "--eval-states", "3", "--test-states", "10", "--controllers", "5", "--horizon", "30",
    "--adam-steps", "100", "--lbfgs-maxiter", "100", "--diversity", "Dp+d,Dp", "--no-progress",
    "--flip-probs", "0,0.2",
]  # fmt: skip
RUNS = [  # prefmpc's margin score has no D^k: its pool runs once
    f"{recipe}/{s}{noise}"
    for noise in ("", "@flip0.2")
    for recipe in ("paper", "prefmpc")
    for s in ("random", "pool", *(("pool[Dp]",) if recipe == "paper" else ()), "qs", "full")
]


def _run(args):
    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    return experiment_cli.main(parser.parse_args(args))


def _body(path):
    """results.json without its timing block (the last top-level key)."""
    text = path.read_text()
    return text[: text.index('"timing"')]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The tiny experiment twice: in this process, and with two worker processes."""
    dirs = {}
    for name, jobs in (("a", "1"), ("par", "2")):
        out = tmp_path_factory.mktemp(name)
        assert _run([*TINY, "--jobs", jobs, "--out", str(out)]) == 0
        dirs[name] = out
    return dirs


def test_outputs_exist_and_are_valid(runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    out = runs["a"]
    for name in ("fig1_settling.png", "fig2_diversity.png", "fig3_labels.png"):
        img = mpimg.imread(out / name)
        assert img.ndim == 3
        assert img.shape[0] > 100
        assert img.shape[1] > 100
    tables = (out / "tables.md").read_text()
    for full in ("paper/full", "prefmpc/full", "prefmpc/full@flip0.2"):
        assert f"## Table 1: pool-based AL vs {full}" in tables
        assert f"## Table 2: query-synthesis AL vs {full}" in tables
    assert "| paper/pool[Dp]@flip0.2 " in tables
    assert "## Labels needed to reach a target" in tables
    assert "## Paired differences against the best C^0" in tables
    assert "± " in tables  # two seeds: confidence intervals


def test_results_schema(runs):
    doc = json.loads((runs["a"] / "results.json").read_text())
    assert list(doc) == ["schema", "config", "seeds", "summary", "timing"]
    assert doc["config"]["runs"] == RUNS
    assert list(doc["seeds"]) == ["0", "1"]
    for seed in doc["seeds"].values():
        assert list(seed["strategies"]) == doc["config"]["runs"]
        for run in seed["strategies"].values():
            theta = run["theta"]
            assert np.asarray(theta["Q"]).shape == (6, 6)
            assert np.asarray(theta["R"]).shape == (2, 2)
            assert np.asarray(theta["P"]).shape == (6, 6)
            assert run["history"][-1]["theta"] == theta
            iters = [h["iteration"] for h in run["history"]]
            assert iters == ([0] if run["strategy"] == "full" else [0, 1, 2])
            assert run["test_curve"]["n_labels"] == [h["n_labels"] for h in run["history"]]
            assert run["test_curve"]["mean_settling"][-1] == run["final"]["test"]["mean_settling"]
            if run["recipe"] == "prefmpc":
                assert run["unstable_thetas"] == 0
                assert all(h["fit"]["worst_rel_gap"] <= 1e-6 for h in run["history"])
            test = run["final"]["test"]
            assert len(test["settling"]) == len(test["max_u"]) == 10
            assert test["max_settling"] == max(test["settling"])
            vs = run["final"]["vs_full"]
            if run["strategy"] == "full":
                assert vs is None
            else:
                assert 0.0 <= vs["preferred_over_full"] <= 1.0
                assert 0 <= vs["equal_settling"] <= 10
        assert run["n_labels"] == 26  # full: 6 + 20
        best = seed["best_c0"]
        sel = best["selection"]
        key = {c: (v["max_settling"], v["mean_settling"]) for c, v in sel.items()}
        assert best["controller_id"] == min(key, key=key.get)
    summary = doc["summary"]
    assert set(summary["controllers"]) == {*doc["config"]["runs"], "best_c0"}
    assert summary["curves"]["paper/pool"]["iteration"] == [0, 1, 2]
    assert set(summary["paired_vs_best_c0"]) == set(RUNS)
    assert "prefmpc/random" not in summary["paired_vs_random"]
    assert set(summary["labels_to_target"]["prefmpc/pool"]) == {"best_c0", "full"}
    assert set(doc["timing"]) >= {"total_s", "jobs", "per_seed_s", "loops", "workers"}


def test_same_seed_same_bytes_any_jobs(runs):
    """--jobs 1 (in this process) and a 2-worker LocalCluster give the same results.json."""
    assert _body(runs["a"] / "results.json") == _body(runs["par"] / "results.json")
    timing = json.loads((runs["par"] / "results.json").read_text())["timing"]
    assert timing["jobs"] == 2
    assert timing["scheduler"] == "local"
    # two worker processes, one loop at a time each, every one's peak memory measured
    assert len(timing["workers"]) == 2
    assert sum(w["loops"] for w in timing["workers"].values()) == 2 * (len(RUNS) + 1)
    assert all(100 < w["peak_mib"] < 2048 for w in timing["workers"].values())


def test_matches_run_direct():
    """The experiment's runs are run_direct's with the batched simulator (same streams)."""
    al = ALConfig.flat(
        n_controllers=4, n_initial=6, n_pool=8, n_eval=3, iterations=2, horizon=8, n_steps=10,
        adam_steps=50, lbfgs_maxiter=50, recipe="paper",
    )  # fmt: skip
    config = ex.ExperimentConfig(seeds=(3,), recipes=("paper",), n_test=4, al=al)
    seed = run_seed(config, 3)
    plant = oscillating_masses()
    direct = run_direct(
        ALConfig.flat(**{**al.to_flat(), "seed": 3}), plant, simulator=BatchSimulator(plant, 8)
    )
    for name, res in direct.items():
        run = seed["strategies"][f"paper/{name}"]
        assert run["theta"] == res.final.theta.to_dict()
        expected = [json.loads(json.dumps(h.as_dict())) for h in res.history]
        for h in expected:  # the experiment names its loops "<recipe>/<strategy>"
            h["controller_id"] = f"paper/{h['controller_id']}"
        assert run["history"] == expected


def test_compare_to_full_definition():
    kL = np.array([5, 6, 7, 30])
    uL = np.array([1.0, 2.0, 0.5, 1.0])
    kF = np.array([5, 7, 7, 20])
    uF = np.array([2.0, 1.0, 0.5, 0.5])
    out = compare_to_full(kL, uL, kF, uF)
    # states 0 and 2 equal; scale = mean of full's max|u| over all states = 1.0
    assert out["equal_settling"] == 2
    assert out["u_scale"] == pytest.approx(1.0)
    assert out["u_full"] == pytest.approx({"avg": 1.25, "max": 2.0, "min": 0.5})
    assert out["u_learned"] == pytest.approx({"avg": 0.75, "max": 1.0, "min": 0.5})
    # preferred: 0 (same kappa, less u), 1 (faster), 2 (exact tie -> learned)
    assert out["preferred_over_full"] == pytest.approx(0.75)
    assert out["preferred_and_equal"] == 2
    none = compare_to_full([1], [1.0], [2], [1.0])
    assert none["equal_settling"] == 0
    assert none["u_learned"] is None


def test_ci95():
    v = [1.0, 2.0, 4.0]
    out = ci95(v)
    assert out["mean"] == pytest.approx(7 / 3)
    assert out["ci95"] == pytest.approx(t.ppf(0.975, 2) * np.std(v, ddof=1) / math.sqrt(3))
    one = ci95([2.0, None])
    assert one["n"] == 1
    assert one["ci95"] is None
    assert ci95([None])["mean"] is None


def test_parse_seeds_and_lists():
    assert ex.parse_seeds("0-9") == tuple(range(10))
    assert ex.parse_seeds("0,3,5") == (0, 3, 5)
    assert ex.parse_seeds("2") == (2,)
    assert ex.parse_seeds("5,0-2,2") == (0, 1, 2, 5)
    for bad in ("", "a", "3-1", "-2", "1-x"):
        with pytest.raises(ValueError, match="seed"):
            ex.parse_seeds(bad)
    assert ex.parse_list("pool,qs,pool", ("random", "pool", "qs"), "s") == ("pool", "qs")
    with pytest.raises(ValueError, match="choose from"):
        ex.parse_list("pool,bogus", ("pool",), "strategies")
    assert ex.parse_floats("0,0.1,0", "noise") == (0.0, 0.1)
    with pytest.raises(ValueError, match="noise"):
        ex.parse_floats("0,1.5", "noise")
    config = ex.ExperimentConfig(seeds=(0,), recipes=("paper",), diversity=("Dp", "Dp+d", "1"))
    names = [r.name for r in config.runs()]
    assert names == [f"paper/{n}" for n in ("random", "pool[Dp]", "pool", "pool[1]", "qs", "full")]


def test_cli_rejects_bad_input(tmp_path, capsys):
    assert _run(["--seeds", "x", "--out", str(tmp_path)]) == 2
    assert "bad seed" in capsys.readouterr().err
    assert _run(["--strategies", "pool,magic", "--out", str(tmp_path)]) == 2
    assert _run(["--diversity", "Dq", "--out", str(tmp_path)]) == 2
    assert _run(["--jobs", "0", "--out", str(tmp_path)]) == 2
    assert _run(["--recipes", "mine", "--out", str(tmp_path)]) == 2
    assert _run(["--flip-probs", "2", "--out", str(tmp_path)]) == 2
    assert _run(["--acquisition", "nope", "--out", str(tmp_path)]) == 2


def test_a_dry_run_checks_the_configuration_and_runs_nothing(tmp_path, capsys):
    out = tmp_path / "never"
    assert _run(["--seeds", "0-19", "--flip-probs", "0,0.1", "--dry-run", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "a valid configuration: 20 seeds" in said
    assert "label noise 0.0,0.1" in said
    assert not out.exists()
    assert _run(["--seeds", "0-19", "--acquisition", "nope", "--dry-run", "--out", str(out)]) == 2


def test_every_alconfig_field_but_the_experiments_lists_is_an_option():
    import argparse

    from prefmpc_common.config import given
    from prefmpc_learner.config.settings import AL_SETTINGS

    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    args = parser.parse_args(["--out", "x", "--controllers", "4", "--cv-folds", "3",
                              "--rho-grid", "0.1,1", "--diagonal"])  # fmt: skip
    assert given(args, experiment_cli.OPTIONS) == {
        "n_controllers": 4, "cv_folds": 3, "rho_grid": [0.1, 1.0], "diagonal": True
    }  # fmt: skip
    options = {a.dest for a in parser._actions}
    assert {s.name for s in AL_SETTINGS} - {s.name for s in experiment_cli.OPTIONS} == set(
        experiment_cli.EXPERIMENT_LISTS
    )
    assert {s.name for s in experiment_cli.OPTIONS} <= options


def test_one_seed_tables_say_no_ci(tmp_path):
    args = [a if a != "0-1" else "4" for a in TINY]
    args = [*args, "--strategies", "pool,full", "--diversity", "Dp+d", "--jobs", "1",
            "--recipes", "prefmpc", "--flip-probs", "0"]  # fmt: skip
    assert _run([*args, "--out", str(tmp_path)]) == 0
    tables = (tmp_path / "tables.md").read_text()
    assert "n=1, no CI" in tables
    assert "±" not in tables
    assert "## Table 1" in tables
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["config"]["runs"] == ["prefmpc/pool", "prefmpc/full"]
    assert doc["summary"]["paired_vs_random"] == {}


def test_an_experiment_of_full_alone_writes_its_tables_without_curve_figures(tmp_path):
    args = [a if a != "0-1" else "4" for a in TINY]
    args = [*args, "--strategies", "full", "--diversity", "Dp+d", "--jobs", "1",
            "--recipes", "prefmpc", "--flip-probs", "0"]  # fmt: skip
    assert _run([*args, "--out", str(tmp_path)]) == 0
    assert (tmp_path / "tables.md").exists()
    assert not list(tmp_path.glob("*.png"))
    run = json.loads((tmp_path / "results.json").read_text())["seeds"]["4"]["strategies"]
    # full searched as often as an AL run's last theta (iterations + 1 = 3 times, chained)
    assert run["prefmpc/full"]["history"][0]["fit"]["search_runs"] == 3


def test_the_peers_run_once_per_noise_level_beside_the_recipes(tmp_path):
    """glisp and prefbo: no recipe, named by the strategy, every label in their curves; the
    tables give test settling at 10 labels (the budget: 8 + 2) and wall time per label."""
    args = list(TINY)
    args[args.index("--initial-size") + 1] = "8"
    args = [*args, "--strategies", "random,glisp,prefbo", "--diversity", "Dp+d", "--jobs", "1",
            "--recipes", "prefmpc", "--flip-probs", "0,0.2"]  # fmt: skip
    assert _run([*args, "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    names = ["prefmpc/random", "glisp", "prefbo"]
    assert doc["config"]["runs"] == [*names, *(f"{n}@flip0.2" for n in names)]
    for seed in doc["seeds"].values():
        for name in ("glisp", "prefbo@flip0.2"):
            run = seed["strategies"][name]
            assert run["recipe"] is None
            assert run["n_labels"] == 10
            assert run["test_curve"]["n_labels"] == list(range(1, 11))
    at = doc["summary"]["at_labels"]
    assert set(at["glisp"]) == {"10"}
    assert set(at["prefmpc/random"]) == {"10"}
    assert at["prefbo"]["10"]["n"] == 2
    assert "glisp" not in doc["summary"]["paired_vs_random"]
    assert set(doc["summary"]["labels_to_target"]["glisp"]) == {"best_c0"}
    assert all(
        set(t["loop"]) == set(doc["config"]["runs"]) for t in doc["timing"]["per_seed_s"].values()
    )
    tables = (tmp_path / "tables.md").read_text()
    assert "## Test settling against labels" in tables
    section = tables[tables.index("## Test settling against labels") :].splitlines()
    row = next(line for line in section if line.startswith("| glisp@flip0.2 "))
    assert row.count("n/a") == 3
    assert "±" in row
