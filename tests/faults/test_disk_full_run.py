"""The disk of the recording fills up in the middle of a run: the recorder says so once (the bag
and the system's reason), stops and exits EXIT_CANNOT_WRITE; `prefmpc run` ends at once with the
reason, where, and what is kept (exit EXIT_CANNOT_WRITE), never a restart loop nor a traceback;
the labels and the bag flushed before the fault read back whole.

The bag goes to a 16 MiB tmpfs of its own (`--set recorder.output=...`; root mounts it) that a
ballast file fills while the run is going; the labels stay on the test's disk.
"""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fault_helpers import TALLY, fill_up, tally, tmpfs
from prefmpc_analysis.recording import read
from prefmpc_bringup.bag_writer import BagWriteError, BagWriter
from prefmpc_bringup.recorder_node import EXIT_CANNOT_WRITE, STOPPED

SIZES = [
    "--iterations",
    "20",
    "--pool-size",
    "12",
    "--initial-size",
    "5",
    "--eval-states",
    "3",
    "--controllers",
    "4",
]  # fmt: skip  (more iterations than the test lets it run)
ENDS_WITHIN = 10.0  # s from the ballast to the run's end (a flush period, then SIGINT to all)


@pytest.fixture
def bag_disk(tmp_path):
    folder = tmp_path / "bagdisk"
    with tmpfs(folder, "size=16m") as mounted:
        if not mounted:
            pytest.skip("filling a disk needs root (a tmpfs)")
        yield folder


def _lines(path: Path) -> int:
    return len(path.read_bytes().splitlines()) if path.exists() else 0


def _records_states(bag: Path) -> bool:
    """Whether the bag's flushed part (read as a truncated bag) holds a /plant/state message."""
    try:
        return any(m.topic == "/plant/state" for m in read(bag).messages)
    except Exception:  # a chunk being written: not yet
        return False


def test_the_bag_writer_fails_for_good_and_keeps_what_it_flushed(bag_disk):
    writer = BagWriter(bag_disk / "bag", flush_period=10.0)
    channel = writer.add_topic("/plant/episode", "std_msgs/msg/String")
    payload = bytes(range(256)) * 16
    for i in range(20):
        writer.write(channel, payload, 1_000 + i)
    writer.flush()
    fill_up(bag_disk)

    def write_on() -> None:
        for i in range(20, 10_000):  # incompressible: its first chunk (1 MiB) cannot fit
            writer.write(channel, os.urandom(4096), 1_000 + i)

    with pytest.raises(BagWriteError) as caught:
        write_on()
    assert caught.value.errno == errno.ENOSPC
    assert str(caught.value) == f"cannot write {writer.path}: No space left on device"
    with pytest.raises(BagWriteError):  # for good
        writer.write(channel, payload, 10**9)
    writer.close()  # releases the file, raises nothing
    recording = read(bag_disk / "bag")
    assert recording.truncated
    assert len(recording.messages) >= 20


def _run(out: Path, bag: Path, log: Path, *flags: str) -> subprocess.Popen:
    with log.open("w") as stream:
        return subprocess.Popen(
            [sys.executable, "-m", "prefmpc_bringup.cli", "run", *flags, "--out", str(out),
             "--set", f"recorder.output={bag}", *SIZES],
            stdout=stream, stderr=subprocess.STDOUT,
        )  # fmt: skip


@pytest.mark.parametrize("mode", ["--processes", "one process"])
def test_a_disk_that_fills_up_mid_run_ends_the_run_at_once(tmp_path, bag_disk, mode):
    out, log, bag = tmp_path / "run", tmp_path / "run.log", bag_disk / "bag"
    flags = ("--processes",) if mode == "--processes" else ()
    run = _run(out, bag, log, *flags)
    labels, mcap = out / "labels.jsonl", bag / "bag_0.mcap"
    try:
        deadline = time.monotonic() + 240
        # a run under way: labels given and plant states in the chunks on the disk (in
        # --processes the recorder may discover /plant/state after its first chunks)
        while (_lines(labels) < 2 or not mcap.exists() or mcap.stat().st_size < 8192
               or not _records_states(bag)):  # fmt: skip
            assert run.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "no labels and no bag in 240 s"
            time.sleep(0.05)
        fill_up(bag_disk)
        filled, filled_wall = time.monotonic(), time.time()
        code = run.wait(timeout=60)
        took = time.monotonic() - filled
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    text = log.read_text()
    assert code == EXIT_CANNOT_WRITE, text
    assert took < ENDS_WITHIN, f"the run ended {took:.1f} s after the disk filled up"
    reason = f"cannot write {mcap}: No space left on device"
    assert f"prefmpc run: the disk is full or not writable: the recorder {reason}" in text
    assert f"labels in {labels}" in text
    assert f"prefmpc run --resume {out}" in text
    assert "Traceback" not in text
    assert "restart" not in text.replace("--resume", "")  # no [supervisor] restart
    recorder_log = out / "logs" / "recorder.log"
    said = [
        line
        for line in (recorder_log.read_text() if flags else text).splitlines()
        if STOPPED + reason in line
    ]
    assert len(said) == 1  # one clear error
    stamp = re.search(r"\[(\d+\.\d+)\]", said[0])
    assert stamp is not None
    error_after = float(stamp[1]) - filled_wall  # the log line's wall-clock stamp
    if flags:
        assert "Traceback" not in recorder_log.read_text()
    records = [json.loads(line) for line in labels.read_bytes().splitlines()]
    assert len(records) >= 2  # every line whole
    assert not (out / "summary.json").exists()
    recording = read(bag)  # what was flushed before the fault reads back
    assert recording.truncated
    assert any(m.topic == "/plant/state" for m in recording.messages)
    kind = f"storage: full disk mid-run (recorder, {mode})"
    tally(kind, "ended at once")
    TALLY[kind]["seconds to the error"] = round(error_after, 1)
    TALLY[kind]["seconds to the end"] = round(took, 1)
    TALLY[kind]["labels kept"] = len(records)
