"""What the human node shares with its front ends (the web page, the terminal prompt): the state
they show and the answers and withdrawals they send. Neither touches rclpy; the node drains them
on its executor thread and settles each one's verdict."""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
from dataclasses import dataclass
from typing import Any

ANSWER_WAIT = 10.0  # seconds a front end waits for the node's verdict on an answer


@dataclass
class InboxAnswer:
    """An answer from the page or the terminal on its way to the node, with the Future the node
    settles with its verdict."""

    query_id: str
    choice: str
    comment: str
    source: str
    verdict: concurrent.futures.Future  # result: (accepted, reason)


@dataclass
class InboxWithdrawal:
    """A withdrawal of an earlier answer from the page or the terminal, with the Future the
    node settles with the learner's verdict."""

    query_id: str
    comment: str
    source: str
    verdict: concurrent.futures.Future  # result: (accepted, reason or the id asked again)


InboxItem = InboxAnswer | InboxWithdrawal
"""What a front end puts in the node's inbox."""


class LabelView:
    """What the page and the terminal show (the latest state, with a version), shared by the
    node thread, the web loop and the terminal thread."""

    def __init__(self) -> None:
        self._lock = threading.Condition()
        self._state: dict[str, Any] = {"version": 0, "pending": [], "answered": []}
        self._waiters: list[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = []

    def publish(self, state: dict[str, Any]) -> None:
        """Replace the state (any thread) and wake every page waiting for a change."""
        with self._lock:
            self._state = {**state, "version": self._state["version"] + 1}
            waiters, self._waiters = self._waiters, []
            self._lock.notify_all()
        for loop, event in waiters:
            loop.call_soon_threadsafe(event.set)

    def get(self) -> dict[str, Any]:
        with self._lock:
            return self._state

    def wait_changed(self, version: int) -> dict[str, Any]:
        """The state once its version differs from `version` (blocks: threads other than loops)."""
        with self._lock:
            self._lock.wait_for(lambda: self._state["version"] != version)
            return self._state

    async def changed(self, version: int) -> dict[str, Any]:
        """The state once its version differs from `version` (web loop only)."""
        event = asyncio.Event()
        with self._lock:
            if self._state["version"] != version:
                return self._state
            self._waiters.append((asyncio.get_running_loop(), event))
        await event.wait()
        return self.get()
