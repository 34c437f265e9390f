"""`prefmpc run`'s command line: parameter overrides and refusing to mix two runs in one folder."""

from __future__ import annotations

import pytest

from prefmpc_bringup.cli import build_parser, main


def parse(*argv: str):
    return build_parser().parse_args(["run", *argv])


def test_only_the_flags_given_become_node_parameters():
    from prefmpc_bringup.run_cli import overrides

    args = parse("--strategy", "qs", "--pool-size", "12", "--set", "oracle.flip_prob=0.25",
                 "--set", "learner.diversity=Dp", "--rho-grid", "0.1,1")  # fmt: skip
    assert overrides(args) == {
        "learner": {"strategy": "qs", "n_pool": 12, "diversity": "Dp", "rho_grid": [0.1, 1.0]},
        "oracle": {"flip_prob": 0.25},
    }
    assert overrides(parse()) == {}  # graph.yaml's (or --params') values stay in force


def test_a_shared_value_is_set_for_every_node_and_never_for_one():
    from prefmpc_bringup.run_cli import overrides

    assert overrides(parse("--horizon", "20", "--set", "eps=0.1")) == {
        "/**": {"horizon": 20, "eps": 0.1}
    }
    with pytest.raises(SystemExit, match=r"horizon is shared by every node.*--set horizon="):
        overrides(parse("--set", "mpc.horizon=20"))


def test_the_plants_old_horizon_parameter_is_refused_with_its_new_name(tmp_path):
    from prefmpc_bringup.run_cli import overrides

    with pytest.raises(SystemExit, match=r"plant\.horizon: .*now 'n_steps'"):
        overrides(parse("--set", "plant.horizon=40"))
    old = tmp_path / "old.yaml"
    old.write_text("plant:\n  ros__parameters:\n    horizon: 40\n")
    with pytest.raises(SystemExit, match=r"now 'n_steps'"):
        overrides(parse("--params", str(old)))


def test_every_alconfig_field_is_a_flag_and_a_described_parameter():
    from prefmpc_learner.config.al_config import ALConfig
    from prefmpc_learner.config.settings import AL_SETTINGS, DESCRIPTIONS

    names = set(ALConfig().to_flat()) - {"strategies"}
    assert {s.name for s in AL_SETTINGS} == names
    assert names <= set(DESCRIPTIONS), "describe the new fields in config.settings.DESCRIPTIONS"
    args = parse(*(f"--{s.name.replace('_', '-')}" for s in AL_SETTINGS if s.kind is bool))
    assert all(getattr(args, s.name) is True for s in AL_SETTINGS if s.kind is bool)


def test_the_light_subcommands_start_without_jax():
    """`prefmpc label` and the others build only their own options: run's and experiment's
    come from ALConfig, whose module imports JAX."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from prefmpc_bringup.cli import build_parser\n"
        "build_parser(['label', '--list'])\n"
        "print('jax' in sys.modules, 'prefmpc_learner.experiment.driver' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"
    assert (
        "--rho-grid" in build_parser(["run"])._subparsers._actions[1].choices["run"].format_help()
    )


def test_a_malformed_set_is_refused():
    from prefmpc_bringup.run_cli import overrides

    with pytest.raises(SystemExit, match=r"NODE\.PARAM=VALUE"):
        overrides(parse("--set", "oracle.flip_prob"))


def test_a_non_empty_results_folder_is_refused(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{}")
    assert main(["run", "--out", str(tmp_path)]) == 2
    assert "exists and is not empty" in capsys.readouterr().err


def test_the_page_beyond_loopback_gets_a_token_printed_with_its_url(tmp_path):
    from prefmpc_bringup.graph_run import RunSettings
    from prefmpc_bringup.run_cli import page_url

    local = RunSettings(out=tmp_path, labeler="human")
    assert page_url(local) == "http://127.0.0.1:8765/"
    assert "token" not in local.parameters("human")
    wide = RunSettings(out=tmp_path, labeler="human", overrides={"human": {"host": "0.0.0.0"}})
    url = page_url(wide)
    token = wide.parameters("human")["token"]  # the human node gets the printed token
    assert url == f"http://0.0.0.0:8765/?token={token}"
    assert len(token) >= 32
    given = {"human": {"host": "::", "port": 9000, "token": "a-given-token-0123456789"}}
    assert page_url(RunSettings(out=tmp_path, labeler="human", overrides=given)) == (
        "http://[::]:9000/?token=a-given-token-0123456789"
    )


@pytest.mark.parametrize(
    ("flags", "reason"),
    [
        (["--strategy", "full"], "not for a graph run"),
        (["--strategy", "nope"], "unknown strategy 'nope'"),
        (["--strategy", "no_such_module_xyz:Strategy"], "cannot import"),
        (["--acquisition", "bald", "--recipe", "paper"], "prefmpc's fit"),
    ],
)
def test_a_learner_it_would_refuse_is_refused_before_any_node_starts(
    tmp_path, capsys, flags, reason
):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), *flags]) == 2
    assert reason in capsys.readouterr().err
    assert not (out / "run.json").exists()  # nothing was started, nothing to resume


def test_a_strategy_given_by_its_import_path_is_taken():
    from prefmpc_bringup.run_cli import learner_problem

    path = "prefmpc_learner.loop.strategies.random:RandomSampling"
    assert learner_problem({"strategy": path}) is None


def test_the_oracle_is_chosen_by_name_or_import_path_with_its_options():
    from prefmpc_bringup.run_cli import overrides

    args = parse("--oracle", "itae", "--oracle-options", "{temperature: 2}")
    assert overrides(args) == {
        "oracle": {"labeller": "itae", "labeller_options": "{temperature: 2}"}
    }
    assert overrides(parse("--oracle", "my.module:make")) == {
        "oracle": {"labeller": "my.module:make"}
    }
    with pytest.raises(SystemExit, match="unknown labeller 'nobody'"):
        overrides(parse("--oracle", "nobody"))
    with pytest.raises(SystemExit, match="need --labeler oracle"):
        overrides(parse("--oracle", "itae", "--labeler", "human"))
    help_text = build_parser(["run"])._subparsers._actions[1].choices["run"].format_help()
    assert "deadline" in help_text
    assert "output_settling" in help_text


def test_the_plant_is_every_nodes_and_brings_its_learning_defaults(tmp_path):
    """--plant sets the shared model; the plant's defaults fill what the user did not set (a
    flag, --set, their own parameter file), shared values for every node."""
    from prefmpc_bringup.run_cli import overrides, with_plant_defaults

    args = parse("--plant", "cartpole", "--horizon", "25")
    assert with_plant_defaults(args, overrides(args)) == {
        "/**": {"model": "cartpole", "horizon": 25, "n_steps": 40, "eps": 0.05},
        "learner": {"c0_log10_range": [-2.0, 2.0]},
    }
    args = parse("--set", "model=planar_quadrotor", "--set", "learner.c0_log10_range=[-1, 1]")
    assert with_plant_defaults(args, overrides(args)) == {
        "/**": {"model": "planar_quadrotor", "horizon": 20, "n_steps": 60, "eps": 0.05},
        "learner": {"c0_log10_range": [-1, 1]},
    }
    own = tmp_path / "own.yaml"
    own.write_text("/**:\n  ros__parameters:\n    model: cartpole\n    horizon: 30\n")
    args = parse("--params", str(own))
    assert with_plant_defaults(args, overrides(args)) == {  # the file's horizon stays
        "/**": {"n_steps": 40, "eps": 0.05},
        "learner": {"c0_log10_range": [-2.0, 2.0]},
    }
    assert with_plant_defaults(parse(), {}) == {}  # the masses: the defaults are theirs


def test_a_bad_plant_stops_the_run_before_any_node_starts(tmp_path, capsys):
    assert main(["run", "--plant", "pendulum", "--out", str(tmp_path / "out")]) == 2
    assert "prefmpc run: unknown plant 'pendulum'" in capsys.readouterr().err
    assert main(["run", "--plant", "no_module:make", "--out", str(tmp_path / "out")]) == 2
    assert "cannot import 'no_module'" in capsys.readouterr().err
    assert not (tmp_path / "out" / "run.json").exists()


def test_an_external_plant_starts_no_plant_node(tmp_path):
    from prefmpc_bringup.graph_run import RunSettings

    assert "plant" in RunSettings(out=tmp_path).nodes
    assert RunSettings(out=tmp_path, external_plant=True).nodes == [
        "mpc", "oracle", "recorder", "learner"
    ]  # fmt: skip
    assert parse("--external-plant").external_plant


def test_the_experiment_takes_the_plants_defaults_unless_given(monkeypatch, tmp_path, capsys):
    from prefmpc_learner.experiment import driver

    seen: list = []

    def run_experiment(config, *args, **kwargs):
        seen.append(config)
        loops = {"total": 0, "ran": 0, "resumed": 0, "missing": 0, "finished_twice": []}
        return {"seeds": {}, "timing": {"total_s": 0.0, "jobs": 1, "loops": loops}, "summary": {}}

    monkeypatch.setattr(driver, "run_experiment", run_experiment)
    main(["experiment", "--plant", "cartpole", "--horizon", "25", "--out", str(tmp_path)])
    sizes = seen[-1].al.sizes
    assert (sizes.horizon, sizes.n_steps, sizes.eps) == (25, 40, 0.05)
    assert seen[-1].al.to_flat()["c0_log10_range"] == (-2.0, 2.0)
    main(["experiment", "--out", str(tmp_path)])  # the masses: the defaults are the dataclass's
    assert (seen[-1].al.sizes.horizon, seen[-1].al.sizes.n_steps) == (30, 30)
    assert main(["experiment", "--plant", "pendulum", "--out", str(tmp_path)]) == 2
    assert "unknown plant 'pendulum'" in capsys.readouterr().err
