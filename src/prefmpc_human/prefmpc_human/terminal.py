"""Terminal mode, when no browser is at hand: the pending pair drawn with plotext, and a prompt.

The prompt runs in its own thread and, like the web page, never touches rclpy: it reads the
node's page state and hands answers to the node's queue.
"""

from __future__ import annotations

import concurrent.futures
import queue
import sys
import threading
from collections.abc import Callable
from typing import Any, TextIO

import plotext

from prefmpc_human.frontends import ANSWER_WAIT, InboxAnswer, LabelView

KEYS = {"1": "first", "l": "first", "2": "second", "r": "second", "t": "tie", "s": "skip"}
HELP = "[1/l] left (first) better  [2/r] right (second) better  [t] tie/can't tell  [s] skip"


def render(state: dict[str, Any], width: int = 120, height: int = 34) -> str:
    """The current pair as text: outputs with the band +-eps (top), inputs with limits (bottom)."""
    current = state["current"]
    figure = plotext.figure
    figure.clear.all()
    figure.plot_size(width, height)
    figure.subplots(2, 2)
    for col, side in enumerate(("first", "second"), 1):
        traj = current[side]
        for row, key, bounds in (
            (1, "y", (-state["eps"], state["eps"])),
            (2, "u", (min(state["u_min"]), max(state["u_max"]))),
        ):
            plot = figure.subplot(row, col)
            for index, values in enumerate(traj[key], 1):
                plot.draw(
                    plot.signal(list(range(len(values))), values).lines().label(f"{key}{index}")
                )
            for bound in bounds:
                plot.line(bound, orientation=0, relative=False)
            what = "positions y, band +-eps" if key == "y" else "inputs u, limits"
            plot.title(f"{'left' if col == 1 else 'right'} {traj['controller']}: {what}")
    return figure.build().string(colorless=True)


class TerminalPrompt:
    """Shows each pending pair and asks for a choice on stdin, until stdin closes."""

    def __init__(
        self,
        page: LabelView,
        inbox: queue.SimpleQueue,
        read: Callable[[str], str] = input,
        out: TextIO = sys.stdout,
    ) -> None:
        self.page, self.inbox, self.read, self.out = page, inbox, read, out
        self.thread = threading.Thread(target=self.run, name="prefmpc-terminal", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def run(self) -> None:
        version = -1
        while True:
            state = self.page.wait_changed(version)
            version = state["version"]
            if state["current"] is None:
                continue
            try:
                choice, comment = self.ask(state)
            except EOFError:
                return
            accepted, reason = self.send(state["current"]["query_id"], choice, comment)
            print("stored" if accepted else f"not stored: {reason}", file=self.out, flush=True)
            version = -1  # show what is pending now, even if nothing changed meanwhile

    def ask(self, state: dict[str, Any]) -> tuple[str, str]:
        """Draw the pair and read a choice (and an optional comment after it)."""
        counts = state["counts"]
        print(render(state), file=self.out)
        print(
            f"query {state['current']['query_id']} ({counts['pending']} pending, "
            f"{counts['answered']} answered)\n{HELP}",
            file=self.out,
            flush=True,
        )
        while True:
            key, _, comment = self.read("choice [comment]> ").strip().partition(" ")
            if key.lower() in KEYS:
                return KEYS[key.lower()], comment.strip()
            print(HELP, file=self.out, flush=True)

    def send(self, query_id: str, choice: str, comment: str) -> tuple[bool, str]:
        verdict: concurrent.futures.Future = concurrent.futures.Future()
        self.inbox.put(InboxAnswer(query_id, choice, comment, "human:terminal", verdict))
        try:
            return verdict.result(timeout=ANSWER_WAIT)
        except concurrent.futures.TimeoutError:
            return False, f"the node did not take the answer within {ANSWER_WAIT} s"
