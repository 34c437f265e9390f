"""When each recorded message is due on replay: ROS-free scheduling for `prefmpc replay`.

Log times are played back scaled by `rate` from the first selected message, as `ros2 bag play`
does; the `/clock` of a replay is the log time of the message about to go out.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from prefmpc_analysis.recording import RawMessage
from prefmpc_common.names import CLOCK_TOPIC


@dataclass(frozen=True)
class Due:
    offset: float  # wall seconds after the start of a pass
    message: RawMessage


def schedule(
    messages: Sequence[RawMessage], rate: float = 1.0, topics: Iterable[str] | None = None
) -> list[Due]:
    """The selected messages (all but a recorded /clock by default) with their wall offsets.

    The recorded /clock is left out unless asked for: the replay publishes its own.
    """
    if rate <= 0:
        raise ValueError(f"rate must be positive, got {rate}")
    wanted = None if topics is None else set(topics)
    chosen = [
        m for m in messages if (m.topic in wanted if wanted is not None else m.topic != CLOCK_TOPIC)
    ]
    if not chosen:
        return []
    start = chosen[0].log_time
    return [Due((m.log_time - start) * 1e-9 / rate, m) for m in chosen]


class Cursor:
    """Walks a schedule pass by pass: `due(elapsed)` returns what is due and not yet sent."""

    def __init__(self, plan: list[Due], loop: bool = False) -> None:
        self.plan = plan
        self.loop = loop
        self.index = 0
        self.pass_start = 0.0

    @property
    def finished(self) -> bool:
        return not self.plan or (self.index >= len(self.plan) and not self.loop)

    def due(self, elapsed: float) -> list[RawMessage]:
        """Messages due at `elapsed` wall seconds since the replay began, in order."""
        out = []
        while self.plan:
            if self.index >= len(self.plan):
                if not self.loop:
                    break
                self.pass_start += self.plan[-1].offset
                self.index = 0
            item = self.plan[self.index]
            if self.pass_start + item.offset > elapsed:
                break
            out.append(item.message)
            self.index += 1
        return out
