"""Each run measured by its own taste: the taste's mean score of its MPCs, its best C^0's and its
ceiling's, on the seed's held-out test states (issue #28's measure).

A run answered by a scored taste (`labellers.scored.ScoredTaste`: one with a score per run,
lower is better) is scored by that taste without its person model (the exact score, whatever
noise the answers had). Per run: the final MPC's mean score on every test state, the MPC of
each label mark (`stats.LABEL_MARKS`, the history entry with that many labels) on every test
state, and every theta^k on the first ``n_curve`` test states (the curve the labels-to-target
counts read). Per seed and taste: the best C^0 by that taste (chosen on the evaluation states,
never the test states, as the settling-time best C^0 is) and the taste's ceiling
(`experiment.ceiling`, one search per taste for the whole experiment on training states no
seed uses), each on the same test states and curve states.

The gap closed by a run is (best C^0 - run) / (best C^0 - ceiling) of these mean scores:
0 is what a person has without prefmpc, 1 the best MPC that a search with the taste's exact
scores found; below 0 the learned MPC is worse than the best of the ten random controllers.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.experiment.ceiling import ceiling
from prefmpc_learner.jsonio import jsonable
from prefmpc_learner.labellers.noise import NOISE_OPTIONS
from prefmpc_learner.labellers.scored import ScoredTaste
from prefmpc_learner.loop.drive import labeller_of
from prefmpc_learner.trajectory import simulate_batch
from prefmpc_mpc.theta import Theta

__all__ = [
    "CEILING_STREAM",
    "TasteScorer",
    "exact_tastes",
    "gap_closed",
    "taste_ceilings",
]

CEILING_STREAM = 8111
"""The ceiling's training states: ``plant.sample_x0(default_rng([CEILING_STREAM]), n)``, a
stream no seed's problem or test states use (`experiment.ceiling.TRAIN_STREAM` with seed 0's
word dropped: one ceiling serves every seed)."""


def exact_tastes(
    oracles: Sequence[str], plant: Any, al: ALConfig, options: Mapping[str, Mapping[str, Any]]
) -> dict[str, ScoredTaste]:
    """The scored tastes among ``oracles``, built without their person model's options: the
    measure's yardsticks (only their exact ``score_arrays`` is read). An oracle that is no
    scored taste (a user's compare-only labeller) has none and is left out."""
    out = {}
    for oracle in oracles:
        own = {k: v for k, v in (options.get(oracle) or {}).items() if k not in NOISE_OPTIONS}
        labeller = labeller_of(oracle, plant, al, np.random.default_rng(0), own)
        if isinstance(labeller, ScoredTaste):
            out[oracle] = labeller
    return out


class TasteScorer:
    """Scores of thetas' closed loops under several tastes, one batched simulation each."""

    def __init__(self, plant: Any, horizon: int, n_steps: int, tastes: Mapping[str, ScoredTaste]):
        self.plant, self.horizon, self.n_steps, self.tastes = plant, horizon, n_steps, tastes

    def __call__(
        self, theta: Theta, x0s: np.ndarray, only: str | None = None
    ) -> dict[str, np.ndarray]:
        """{taste: (B,) scores of the closed loops of ``theta`` from ``x0s``} (one taste with
        ``only``)."""
        rollout = simulate_batch(self.plant, theta, x0s, self.n_steps, horizon=self.horizon).rollout
        names = self.tastes if only is None else (only,)
        return {n: np.asarray(self.tastes[n].score_arrays(rollout.x, rollout.u)) for n in names}


def gap_closed(run: float, best_c0: float, ceiling: float) -> float | None:
    """(best C^0 - run) / (best C^0 - ceiling); None where the ceiling is no better than the best
    C^0 on these states (no gap to close)."""
    gap = best_c0 - ceiling
    return None if not gap > 0.0 else (best_c0 - run) / gap


def _key(plant_name: str, oracle: str, options: Mapping[str, Any], settings: dict) -> str:
    text = json.dumps([plant_name, oracle, dict(options), settings], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def taste_ceilings(
    plant_name: str,
    tastes: Mapping[str, ScoredTaste],
    options: Mapping[str, Mapping[str, Any]],
    *,
    budget: int,
    n_train: int,
    horizon: int,
    n_steps: int,
    cache: Path | None = None,
) -> dict[str, dict[str, Any]]:
    """The ceiling of every taste: {"theta", "train_score", "evaluations", "seconds"}, the CMA-ES
    search of `experiment.ceiling` over the diagonal family with ``budget`` evaluations on
    ``n_train`` training states (`CEILING_STREAM`). With ``cache`` (a folder) a search with the
    same plant, taste, options and settings is read back instead of run again."""
    from prefmpc_plant.model import plant_by_name

    plant = plant_by_name(plant_name)
    train_x0 = np.asarray(
        plant.sample_x0(np.random.default_rng([CEILING_STREAM]), n_train), dtype=float
    )
    settings = {"budget": budget, "n_train": n_train, "horizon": horizon, "n_steps": n_steps,
                "family": "diagonal", "stream": CEILING_STREAM}  # fmt: skip
    out = {}
    for oracle, taste in tastes.items():
        path = None
        if cache is not None:
            key = _key(plant_name, oracle, options.get(oracle, {}), settings)
            path = cache / f"{oracle.replace(':', '_')}-{key}.json"
            if path.exists():
                saved = json.loads(path.read_text())
                out[oracle] = {**saved, "theta": Theta.from_dict(saved["theta"])}
                continue
        t0 = time.perf_counter()
        found = ceiling(taste, plant, train_x0, budget=budget, seed=0, horizon=horizon,
                        n_steps=n_steps)  # fmt: skip
        entry = {
            "theta": found.theta,
            "train_score": found.train_score,
            "evaluations": found.evaluations,
            "seconds": time.perf_counter() - t0,
            "settings": settings,
        }
        out[oracle] = entry
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(jsonable({**entry, "theta": found.theta.to_dict()})))
            tmp.replace(path)
    return out
