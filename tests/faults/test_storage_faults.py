"""A read-only output folder and a disk that fills up: a clear error at once, naming the file
and the system's reason, never a crash later nor a damaged log.

The folders are real file systems: a read-only tmpfs and a 64 KiB tmpfs that fills up (root
mounts them; as another user the read-only folder is a chmod 555 one and the full disk skips).
"""

from __future__ import annotations

import errno
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from fault_helpers import ROOT, X0, fill_up, tally, tmpfs, valid_trajectory, wait_for
from prefmpc_common import names
from prefmpc_common.durable_log import DurableLog, DurableLogError
from prefmpc_human.human_node import HumanNode
from prefmpc_msgs.srv import Answer, Compare


@pytest.fixture
def read_only_dir(tmp_path):
    folder = tmp_path / "ro"
    with tmpfs(folder, "ro,size=64k") as mounted:
        if not mounted:
            if ROOT:
                pytest.fail("root could not mount a read-only tmpfs")
            folder.mkdir(exist_ok=True)
            folder.chmod(0o555)
        yield folder
        if not mounted:
            folder.chmod(0o755)


@pytest.fixture
def small_disk(tmp_path):
    """A 64 KiB file system, and a function that fills it up to its last bytes."""
    folder = tmp_path / "small"
    with tmpfs(folder, "size=64k") as mounted:
        if not mounted:
            pytest.skip("filling a disk needs root (a 64 KiB tmpfs)")

        yield folder, lambda: fill_up(folder)


def test_a_log_in_a_read_only_folder_fails_when_opened(read_only_dir):
    with pytest.raises(DurableLogError) as caught:
        DurableLog(read_only_dir / "run" / "labels.jsonl")
    assert str(read_only_dir / "run") in str(caught.value)
    assert caught.value.errno in (errno.EROFS, errno.EACCES)
    tally("storage: read-only folder (log)", "rejected")


def test_a_full_disk_fails_the_record_and_leaves_the_log_whole(small_disk):
    folder, fill = small_disk
    log = DurableLog(folder / "labels.jsonl")
    log.append({"label": 0, "text": "before"})
    fill()
    record = {"label": 1, "text": "x" * 20_000}
    with pytest.raises(DurableLogError) as caught:
        log.append(record)  # 20 kB: more than the last free page
    assert caught.value.errno == errno.ENOSPC
    assert f"cannot write {folder / 'labels.jsonl'}: No space left on device" in str(caught.value)
    assert log.load()[0] == {"label": 0, "text": "before"}
    assert log.path.read_bytes().endswith(b"\n")  # no partial line left
    (folder / "filler").unlink()  # space again: the next record is whole
    log.append({"label": 2, "text": "after"})
    assert log.load()[-1] == {"label": 2, "text": "after"}
    assert all(r in ({"label": 0, "text": "before"}, record) for r in log.load()[:-1])
    tally("storage: full disk (log)", "rejected")


def _human(context, store: Path) -> HumanNode:
    overrides = [Parameter("store", value=str(store)), Parameter("web", value=False)]
    return HumanNode(context=context, parameter_overrides=overrides)


def test_the_human_node_refuses_what_it_cannot_store_and_keeps_serving(
    ros_context, executor, small_disk
):
    folder, fill = small_disk
    human = _human(ros_context, folder / "q.jsonl")
    executor.add_node(human)
    client_node = human.create_client  # the node's own context: a client in the same graph
    compare = client_node(Compare, names.COMPARE_SERVICE)
    answer = client_node(Answer, names.ANSWER_SERVICE)
    assert wait_for(executor, compare.service_is_ready)

    def call(client, request):
        future = client.call_async(request)
        assert wait_for(executor, future.done)
        return future.result()

    pending = Compare.Request(query_id="stored", first=valid_trajectory(X0, seed=1),
                              second=valid_trajectory(X0, seed=2))  # fmt: skip
    waiting = compare.call_async(pending)
    assert wait_for(executor, lambda: "stored" in human.store.pending)
    fill()
    big = Compare.Request(query_id="big", first=valid_trajectory(X0, steps=400, seed=3),
                          second=valid_trajectory(X0, steps=400, seed=4))  # fmt: skip
    reply = call(compare, big)
    assert reply.preferred == Compare.Response.SKIPPED
    store = folder / "q.jsonl"
    assert reply.comment == f"not stored: cannot write {store}: No space left on device"
    assert "big" not in human.store.pending
    tally("storage: full disk (human query)", "rejected")
    fill()  # (the refused query gave its pages back)
    # 1000 characters that JSON escapes to 6,000 bytes: more than the file's last page has left
    reply = call(answer, Answer.Request(query_id="stored", choice=0, comment="é" * 1000))
    assert not reply.accepted
    assert (
        reply.reason == f"not stored: cannot write {store}: No space left on device; answer again"
    )
    assert "stored" in human.store.pending
    assert not waiting.done()
    tally("storage: full disk (human answer)", "rejected")

    (folder / "filler").unlink()
    assert call(answer, Answer.Request(query_id="stored", choice=1)).accepted
    assert wait_for(executor, waiting.done)
    assert waiting.result().preferred == Compare.Response.PREFER_SECOND
    restarted = DurableLog(folder / "q.jsonl").load()
    assert [r["event"] for r in restarted] == ["query", "answer"]


def test_prefmpc_run_refuses_an_unwritable_output_folder_at_once(read_only_dir):
    command = [sys.executable, "-m", "prefmpc_bringup.cli", "run", "--out", str(read_only_dir)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2, done.stderr
    assert f"prefmpc run: cannot write to {read_only_dir}" in done.stderr
    assert "Traceback" not in done.stderr
    tally("storage: read-only folder (prefmpc run)", "rejected")


def test_prefmpc_run_refuses_a_full_disk_at_once(small_disk):
    folder, fill = small_disk
    fill()
    out = folder / "run"
    command = [sys.executable, "-m", "prefmpc_bringup.cli", "run", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2, done.stderr
    assert f"prefmpc run: cannot write to {out}: No space left on device" in done.stderr
    tally("storage: full disk (prefmpc run)", "rejected")


def test_the_learner_refuses_a_read_only_output_folder_when_it_starts(ros_context, read_only_dir):
    from prefmpc_learner.learner_node import LearnerNode

    overrides = [
        Parameter("output_dir", value=str(read_only_dir / "run")),
        Parameter("n_controllers", value=2),
        Parameter("n_initial", value=1),
        Parameter("n_pool", value=2),
        Parameter("n_eval", value=1),
    ]
    with pytest.raises(DurableLogError, match=r"cannot write .*run"):
        LearnerNode(context=ros_context, parameter_overrides=overrides)
    tally("storage: read-only folder (learner)", "rejected")


def test_a_line_cut_by_a_kill_is_ended_when_the_log_opens_again(tmp_path):
    path = tmp_path / "labels.jsonl"
    path.write_bytes(b'{"label": 0}\n{"label": 1, "te')  # killed in the middle of a write
    log = DurableLog(path)
    log.append({"label": 2})
    with pytest.warns(UserWarning, match="skipped a damaged line"):
        assert log.load() == [{"label": 0}, {"label": 2}]
    tally("storage: line cut by a kill (log)", "rejected")
