"""The progress display of a sweep: a tqdm bar over its loops (done of all, the rate and the ETA of
what is left) with the running and failed counts, and a line per failed loop as it fails."""

from __future__ import annotations

import sys

from tqdm import tqdm

__all__ = ["SweepProgress"]


class SweepProgress:
    """``total`` tasks, ``done`` of them finished before (a resumed sweep's, not in the ETA);
    the bar only on a terminal unless ``enabled`` is False; failures always on stderr."""

    def __init__(self, total: int, done: int, enabled: bool = True) -> None:
        self._bar = tqdm(
            total=total,
            initial=done,
            desc="sweep",
            unit="loop",
            file=sys.stderr,
            disable=None if enabled else True,
            dynamic_ncols=True,
        )
        self.failed = 0

    def __enter__(self) -> SweepProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self._bar.close()

    def status(self, running: int, workers: int) -> None:
        """The loops running now and the cluster's workers."""
        self._bar.set_postfix_str(
            f"running {running}, failed {self.failed}, workers {workers}", refresh=True
        )

    def finished(self, what: str) -> None:
        """A loop finished (``what`` names it)."""
        self._bar.set_description_str(f"sweep ({what})", refresh=False)
        self._bar.update(1)

    def fail(self, message: str) -> None:
        """A loop failed: say so now, the bar goes on."""
        self.failed += 1
        self._bar.write(f"prefmpc experiment: {message}", file=sys.stderr)

    def say(self, message: str) -> None:
        self._bar.write(f"prefmpc experiment: {message}", file=sys.stderr)
