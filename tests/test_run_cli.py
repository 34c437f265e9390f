"""`prefmpc run`'s command line: parameter overrides and refusing to mix two runs in one folder."""

from __future__ import annotations

import pytest

from prefmpc_bringup.cli import build_parser, main


def parse(*argv: str):
    return build_parser().parse_args(["run", *argv])


def test_flags_become_node_parameters():
    from prefmpc_bringup.run_cli import overrides

    args = parse("--strategy", "qs", "--pool-size", "12", "--set", "oracle.flip_prob=0.25",
                 "--set", "learner.diversity=Dp")  # fmt: skip
    assert overrides(args) == {
        "learner": {"strategy": "qs", "iterations": 20, "seed": 0, "n_pool": 12, "diversity": "Dp"},
        "oracle": {"flip_prob": 0.25},
    }


def test_a_malformed_set_is_refused():
    from prefmpc_bringup.run_cli import overrides

    with pytest.raises(SystemExit, match=r"NODE\.PARAM=VALUE"):
        overrides(parse("--set", "flip_prob=0.25"))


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
