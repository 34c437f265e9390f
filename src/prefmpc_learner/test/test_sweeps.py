"""Tests of the experiment as a Dask sweep: the store of finished loops, resuming, kills of a
worker and of the driver, failures, a running cluster by its address, the progress display."""

import argparse
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from prefmpc_learner.experiment import cli as experiment_cli
from prefmpc_learner.experiment.config import BEST_C0, ExperimentConfig
from prefmpc_learner.experiment.driver import sweep_tasks
from prefmpc_learner.experiment.progress import SweepProgress
from prefmpc_learner.experiment.store import LoopStore, StoreError, Task

TESTS = Path(__file__).resolve().parents[3] / "tests"
SIZES = [
    "--iterations", "2", "--pool-size", "20", "--initial-size", "6", "--eval-states", "3",
    "--test-states", "10", "--controllers", "5", "--horizon", "30", "--recipes", "prefmpc",
    "--no-progress",
]  # fmt: skip
SWEEP = [*SIZES, "--seeds", "0", "--strategies", "random,sweep_plugins:Slow,qs,full"]
"""One seed, four loops and the best C^0; the Slow loop takes seconds, so a kill finds it."""
N_TASKS = 5


def _run(args):
    parser = argparse.ArgumentParser()
    experiment_cli.add_arguments(parser)
    return experiment_cli.main(parser.parse_args(args))


def _body(out):
    """results.json without its timing block (the last top-level key)."""
    text = (out / "results.json").read_text()
    return text[: text.index('"timing"')]


def _journal(out):
    """(pid, event, seed/run) of every journal line, in each process's order."""
    lines = []
    for path in sorted((out / "loops" / "journal").glob("*.jsonl")):
        pid = int(path.stem.rsplit("-", 1)[1])
        for line in path.read_text().splitlines():
            e = json.loads(line)
            lines.append((pid, e["event"], f"{e['seed']}/{e['run']}"))
    return lines


def _running(out):
    """{seed/run: pid} of the loops started and not finished, by the journals."""
    started = {}
    for pid, event, key in _journal(out) if (out / "loops" / "journal").exists() else []:
        if event == "start":
            started[key] = pid
        else:
            started.pop(key, None)
    return started


def _finished(out):
    return sum(1 for _ in LoopStore(out / "loops").finished())


def _wait(condition, timeout=240.0, what="the sweep"):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def _finishes(out):
    """How many times each task of `SWEEP` ran to its end (the journals)."""
    strategies = ("random", "sweep_plugins:Slow", "qs", "full")
    config = ExperimentConfig(seeds=(0,), recipes=("prefmpc",), strategies=strategies)
    assert len(sweep_tasks(config)) == N_TASKS
    return LoopStore(out / "loops").finishes(sweep_tasks(config))


def _env():
    """This environment, with the test strategies importable (`sweep_plugins`)."""
    path = os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


def _cli(args, out):
    """`prefmpc experiment` in a process of its own."""
    cmd = [sys.executable, "-m", "prefmpc_learner.experiment.cli", *args, "--out", str(out)]
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    return subprocess.Popen(cmd, env=_env(), **pipes)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep uninterrupted, in this process (--jobs 1)."""
    out = tmp_path_factory.mktemp("reference")
    assert _run([*SWEEP, "--jobs", "1", "--out", str(out)]) == 0
    return out


def test_every_loop_is_stored_as_it_finishes_and_once(reference):
    store = LoopStore(reference / "loops")
    names = ["prefmpc/random", "prefmpc/sweep_plugins:Slow", "prefmpc/qs", "prefmpc/full", BEST_C0]
    assert sorted(store.finished()) == sorted(Task(0, n) for n in names)
    assert (reference / "loops" / "0" / "prefmpc%2Fsweep_plugins%3ASlow.json").exists()
    assert not list((reference / "loops").rglob("*.tmp"))
    assert set(_finishes(reference).values()) == {1}
    doc = json.loads((reference / "results.json").read_text())
    assert doc["timing"]["loops"] == {"total": 5, "ran": 5, "resumed": 0, "missing": 0,
                                      "finished_twice": []}  # fmt: skip
    (worker,) = doc["timing"]["workers"].values()  # --jobs 1: this process
    assert worker["loops"] == 5
    assert worker["peak_mib"] > 50


def test_resume_runs_only_the_missing_loops(tmp_path, reference):
    out = tmp_path / "exp"
    shutil.copytree(reference, out)
    for name in ("prefmpc%2Fqs.json", "best_c0.json"):
        (out / "loops" / "0" / name).unlink()
    assert _run([*SWEEP, "--jobs", "1", "--out", str(out), "--resume"]) == 0
    assert _body(out) == _body(reference)
    loops = json.loads((out / "results.json").read_text())["timing"]["loops"]
    assert (loops["ran"], loops["resumed"]) == (2, 3)


def test_a_store_is_never_overwritten_nor_resumed_by_another_sweep(tmp_path, reference, capsys):
    out = tmp_path / "exp"
    shutil.copytree(reference, out)
    assert _run([*SWEEP, "--jobs", "1", "--out", str(out)]) == 2
    assert "already holds 5 finished loop(s)" in capsys.readouterr().err
    assert _run([*SWEEP, "--jobs", "1", "--out", str(out), "--resume", "--steps", "20"]) == 2
    err = capsys.readouterr().err
    assert "holds loops of another sweep" in err
    assert "al" in err
    assert _finished(out) == 5
    (tmp_path / "fresh").mkdir()
    (tmp_path / "fresh" / "results.json").write_text("{}")
    store = LoopStore(tmp_path / "fresh" / "loops")
    with pytest.raises(StoreError, match="holds no sweep store"):
        store.open({"a": 1}, resume=True)


def test_a_sweep_grows_on_resume_and_an_unreachable_scheduler_keeps_its_loops(
    tmp_path, reference, capsys
):
    """More seeds on --resume run only the new seed's loops; an address where no scheduler
    listens is a clear error that runs nothing and keeps the store."""
    out = tmp_path / "exp"
    shutil.copytree(reference, out)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    grown = [*SWEEP, "--seeds", "0-1", "--out", str(out), "--resume"]
    nowhere = ["--scheduler", f"tcp://127.0.0.1:{port}", "--scheduler-timeout", "2"]
    assert _run([*grown, *nowhere]) == 1
    assert f"cannot reach a Dask scheduler at 'tcp://127.0.0.1:{port}'" in capsys.readouterr().err
    assert _finished(out) == 5
    assert _run([*grown, "--jobs", "1"]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert list(doc["seeds"]) == ["0", "1"]
    assert (doc["timing"]["loops"]["ran"], doc["timing"]["loops"]["resumed"]) == (5, 5)
    assert doc["seeds"]["0"] == json.loads((reference / "results.json").read_text())["seeds"]["0"]


def test_a_failing_loop_is_reported_with_its_seed_and_the_rest_kept(tmp_path, capsys):
    out = tmp_path / "exp"
    args = [*SIZES, "--seeds", "0", "--strategies", "random,sweep_plugins:Exploding",
            "--jobs", "1", "--out", str(out)]  # fmt: skip
    assert _run(args) == 1
    err = capsys.readouterr().err
    assert ("failed: seed 0, run prefmpc/sweep_plugins:Exploding (recipe prefmpc, strategy "
            "sweep_plugins:Exploding, diversity Dp+d, flip 0, oracle paper): RuntimeError: "
            "exploding on purpose at iteration 2") in err  # fmt: skip
    assert "incomplete: 1 of 3 loops missing" in err
    doc = json.loads((out / "results.json").read_text())
    (missing,) = doc["missing"]
    assert (missing["seed"], missing["run"]) == (0, "prefmpc/sweep_plugins:Exploding")
    assert missing["error"] == "RuntimeError: exploding on purpose at iteration 2"
    assert "new_pairs" in missing["traceback"]
    assert doc["seeds"] == {}
    assert doc["summary"] is None
    tables = (out / "tables.md").read_text()
    assert "## Incomplete: 1 loop(s) missing" in tables
    assert "| 0      | prefmpc/sweep_plugins:Exploding | RuntimeError: exploding" in tables
    assert sorted(t.run for t in LoopStore(out / "loops").finished()) == [
        BEST_C0, "prefmpc/random"]  # fmt: skip
    assert _run([*args, "--resume"]) == 1  # only the failed loop runs again, and fails again
    assert "failed: seed 0, run prefmpc/sweep_plugins:Exploding" in capsys.readouterr().err
    loops = json.loads((out / "results.json").read_text())["timing"]["loops"]
    assert (loops["ran"], loops["resumed"], loops["missing"]) == (0, 2, 1)


def _kill_mid_sweep(out, victim):
    """Run the sweep on a 2-worker local cluster in a process of its own; once a loop has
    finished and another runs, SIGKILL ``victim(driver, running)``'s pid; return the driver."""
    driver = _cli([*SWEEP, "--jobs", "2"], out)
    _wait(lambda: _finished(out) >= 1 and _running(out), what="a finished and a running loop")
    os.kill(victim(driver, _running(out)), signal.SIGKILL)
    return driver


def test_a_killed_worker_loses_only_its_loop(tmp_path, reference):
    out = tmp_path / "exp"
    killed = {}

    def worker(driver, running):
        key, pid = next(iter(running.items()))
        killed[key] = pid
        return pid

    driver = _kill_mid_sweep(out, worker)
    _, stderr = driver.communicate(timeout=300)
    assert driver.returncode == 0, stderr
    assert _body(out) == _body(reference)
    assert set(_finishes(out).values()) == {1}  # no loop ran twice to its end
    ((key, pid),) = killed.items()
    starts = [p for p, event, k in _journal(out) if k == key and event == "start"]
    # the killed worker started the loop and another one ran it: after the kill, or before it
    # when the scheduler moved the queued task (work stealing), so either order
    assert len(starts) == 2
    assert pid in starts
    assert len(set(starts)) == 2
    assert not psutil.pid_exists(pid)


def test_a_killed_driver_resumes_to_the_same_results(tmp_path, reference):
    out = tmp_path / "exp"
    driver = _kill_mid_sweep(out, lambda driver, running: driver.pid)
    driver.communicate(timeout=60)
    workers = {pid for pid, _, _ in _journal(out)}
    _wait(lambda: not any(psutil.pid_exists(p) for p in workers), timeout=30,
          what="the local cluster's workers to exit with their driver")  # fmt: skip
    kept = _finished(out)
    assert 1 <= kept < N_TASKS
    assert _run([*SWEEP, "--jobs", "2", "--out", str(out), "--resume"]) == 0
    assert _body(out) == _body(reference)
    assert set(_finishes(out).values()) == {1}
    loops = json.loads((out / "results.json").read_text())["timing"]["loops"]
    assert loops["resumed"] == kept


def test_a_running_cluster_by_its_address(tmp_path, reference, capsys):
    """`dask scheduler` and `dask worker` as docs/sweeps.md starts them; --scheduler ADDRESS;
    a scheduler without workers is a clear error."""
    dask = Path(sys.executable).parent / "dask"
    info = tmp_path / "scheduler.json"
    quiet = {"env": _env(), "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
    cluster = [subprocess.Popen([dask, *scheduler, "--scheduler-file", info], **quiet)]
    try:
        _wait(info.exists, timeout=60, what="the scheduler")
        address = json.loads(info.read_text())["address"]
        out = tmp_path / "exp"
        args = [*SWEEP, "--scheduler", address, "--out", str(out)]
        assert _run([*args, "--scheduler-timeout", "2"]) == 1
        assert f"the Dask scheduler at {address} has no worker after 2 s" in capsys.readouterr().err
        worker = ["worker", address, "--nthreads", "1", "--no-dashboard"]
        cluster.append(subprocess.Popen([dask, *worker], **quiet))
        args += ["--scheduler-timeout", "120"]  # its store has no loop yet: a new sweep
        assert _run(args) == 0
        assert _body(out) == _body(reference)
        assert json.loads((out / "results.json").read_text())["timing"]["scheduler"] == address
        assert _run([*args, "--jobs", "2"]) == 2  # --jobs sizes only the local cluster
    finally:
        for proc in reversed(cluster):
            proc.terminate()
            proc.wait(timeout=30)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_shows_done_running_failed_and_the_time_left(monkeypatch):
    screen = _Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    with SweepProgress(total=10, done=2) as bar:
        bar.finished("0/prefmpc/qs")
        bar.fail("failed: seed 0, run prefmpc/pool (...): ValueError: no")
        bar.status(running=2, workers=2)
    text = screen.getvalue()
    assert "3/10" in text
    assert "running 2, failed 1, workers 2" in text
    assert "prefmpc experiment: failed: seed 0, run prefmpc/pool" in text
    assert "<" in text  # tqdm's elapsed<remaining
