"""Terminal mode, when no browser is at hand: the pending pair drawn with plotext, and a prompt.

The prompt runs in its own thread and, like the web page, never touches rclpy: it reads the
node's page state and hands answers and withdrawals to the node's queue. `u` takes back the last
answer, `w QUERY_ID` any answer of the run (the learner asks that pair again).
"""

from __future__ import annotations

import concurrent.futures
import queue
import sys
import threading
from collections.abc import Callable
from typing import Any, TextIO

import plotext

from prefmpc_human.frontends import ANSWER_WAIT, InboxAnswer, InboxItem, InboxWithdrawal, LabelView

KEYS = {"1": "first", "l": "first", "2": "second", "r": "second", "t": "tie", "s": "skip"}
HELP = (
    "[1/l] left (first) better  [2/r] right (second) better  [t] tie/can't tell  [s] skip\n"
    "[u] undo the last answer  [w QUERY_ID] withdraw that answer  (a comment may follow)"
)


def render(state: dict[str, Any], width: int = 120, height: int = 34) -> str:
    """The current pair as text: outputs with the labeller's settling band (top; for a band on
    ||y||_2 that norm is drawn too), inputs with their limits (bottom)."""
    current = state["current"]
    band = (state.get("labeller") or {}).get("band")
    figure = plotext.figure
    figure.clear.all()
    figure.plot_size(width, height)
    figure.subplots(2, 2)
    for col, side in enumerate(("first", "second"), 1):
        traj = current[side]
        for row, key in ((1, "y"), (2, "u")):
            plot = figure.subplot(row, col)
            for index, values in enumerate(traj[key], 1):
                plot.draw(
                    plot.signal(list(range(len(values))), values).lines().label(f"{key}{index}")
                )
            if key == "u":
                bounds = [min(state["u_min"]), max(state["u_max"])]
                what = "inputs u, limits"
            elif band is None:
                bounds, what = [], "positions y (no band)"
            elif band["kind"] == "norm":
                norm = traj["norm"]
                plot.draw(plot.signal(list(range(len(norm))), norm).lines().label("||y||"))
                bounds, what = [band["eps"]], f"positions y, ||y||_2 <= {band['eps']:g}"
            else:
                bounds, what = [-band["eps"], band["eps"]], f"positions y, |y_i| <= {band['eps']:g}"
            for bound in bounds:
                plot.line(bound, orientation=0, relative=False)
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
                key, rest = self.ask(state)
            except EOFError:
                return
            verdict: concurrent.futures.Future = concurrent.futures.Future()
            if key in KEYS.values():
                query_id = state["current"]["query_id"]
                accepted, reason = self.submit(
                    InboxAnswer(query_id, key, rest, "human:terminal", verdict)
                )
                print("stored" if accepted else f"not stored: {reason}", file=self.out, flush=True)
            else:  # "u": the last answer, the rest a comment; "w": an id, then a comment
                target, _, comment = rest.partition(" ") if key == "w" else ("", "", rest)
                target = target or state.get("last_answer") or ""
                if not target:
                    print("nothing to withdraw", file=self.out, flush=True)
                    continue
                accepted, detail = self.submit(
                    InboxWithdrawal(target, comment.strip(), "human:terminal", verdict)
                )
                print(
                    f"withdrawn: {target} (asked again as {detail})"
                    if accepted
                    else f"not withdrawn: {detail}",
                    file=self.out,
                    flush=True,
                )
            version = -1  # show what is pending now, even if nothing changed meanwhile

    def ask(self, state: dict[str, Any]) -> tuple[str, str]:
        """Draw the pair and read a choice, "u" or "w" (and what follows it on the line)."""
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
            if key.lower() == "u" or (key.lower() == "w" and comment.strip()):
                return key.lower(), comment.strip()
            print(HELP, file=self.out, flush=True)

    def submit(self, item: InboxItem) -> tuple[bool, str]:
        """Hand an answer or a withdrawal to the node and wait for its verdict."""
        self.inbox.put(item)
        try:
            return item.verdict.result(timeout=ANSWER_WAIT)
        except concurrent.futures.TimeoutError:
            return False, f"the node did not decide within {ANSWER_WAIT} s"
