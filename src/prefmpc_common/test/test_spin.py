"""Ctrl-C handling of every node's main: one raise per burst, and none lost in a callback."""

from __future__ import annotations

import gc
import os
import signal
import sys

import pytest

from prefmpc_common.spin import interrupt_once


@pytest.fixture
def restored():
    handler, hook = signal.getsignal(signal.SIGUSR1), sys.unraisablehook
    yield
    signal.signal(signal.SIGUSR1, handler)
    sys.unraisablehook = hook


def test_a_burst_of_signals_raises_once(restored):
    seen = interrupt_once(signal.SIGUSR1)
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGUSR1)
    os.kill(os.getpid(), signal.SIGUSR1)  # the second of the burst: no raise
    assert seen.is_set()


def test_a_signal_swallowed_by_a_gc_callback_is_not_printed_and_the_next_one_raises(
    restored, capsys
):
    seen = interrupt_once(signal.SIGUSR1)

    def callback(phase: str, info: dict) -> None:
        if phase == "start":
            os.kill(os.getpid(), signal.SIGUSR1)  # lands inside the callback

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert "Exception ignored" not in capsys.readouterr().err
    assert not seen.is_set()  # re-armed
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGUSR1)
