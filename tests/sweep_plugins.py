"""Strategies for the sweep tests, given to `prefmpc experiment` by import path: one whose loop
fails, one whose loop is slow enough to be killed while it runs."""

from __future__ import annotations

import os
import time
from typing import Any

from prefmpc_learner.loop.strategies.random import RandomSampling


class Exploding(RandomSampling):
    """Random sampling whose loop raises at its second iteration."""

    def new_pairs(self, loop: Any, k: int, pool_ids: list[int]) -> Any:
        if k == 2:
            raise RuntimeError("exploding on purpose at iteration 2")
        return (yield from super().new_pairs(loop, k, pool_ids))


class Slow(RandomSampling):
    """Random sampling that waits ``$SWEEP_SLOW_S`` seconds (default 1) before each iteration's
    pairs; its picks are random sampling's."""

    def new_pairs(self, loop: Any, k: int, pool_ids: list[int]) -> Any:
        time.sleep(float(os.environ.get("SWEEP_SLOW_S", "1")))
        return (yield from super().new_pairs(loop, k, pool_ids))
