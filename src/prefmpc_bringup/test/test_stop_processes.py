"""Tests of prefmpc_bringup.graph_run.stop_processes: how a supervised run ends its nodes."""

import subprocess
import sys
import time

from prefmpc_bringup.graph_run import STOP_GRACE_DEFAULT, stop_processes

DEAF = (
    "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
    "print(1, flush=True); time.sleep(60)"
)
POLITE = (  # KeyboardInterrupt ends it; its handler set as the nodes' `interrupt_once` sets
    # theirs, so an ignored SIGINT inherited from the test's parent (a background job of a
    # script ignores it) does not make it deaf
    "import signal, time; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "print(1, flush=True); time.sleep(60)"
)


def _started(code: str) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    process.stdout.readline()  # its handler is in place
    return process


def test_a_node_that_misses_its_sigint_is_killed_after_its_grace_and_named(capsys):
    deaf, polite = _started(DEAF), _started(POLITE)
    t0 = time.monotonic()
    stop_processes({"plant": deaf, "oracle": polite})
    took = time.monotonic() - t0
    assert polite.returncode != 0  # ended by its KeyboardInterrupt, not killed
    assert polite.returncode != -9
    assert deaf.returncode == -9
    assert took >= STOP_GRACE_DEFAULT
    assert "[supervisor] plant did not stop within 5 s of SIGINT: killed" in capsys.readouterr().out
