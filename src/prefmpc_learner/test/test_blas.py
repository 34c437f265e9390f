"""Tests of prefmpc_learner.blas: the learner's algebra runs on one BLAS thread, whoever calls."""

import numpy as np
import scipy.linalg  # noqa: F401  scipy's own OpenBLAS, so the controllers below see it
from threadpoolctl import ThreadpoolController, threadpool_limits

from prefmpc_learner.blas import one_blas_thread
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.loop import drive
from prefmpc_learner.loop.drive import BatchSimulator, run_direct
from prefmpc_learner.loop.recipes import prefmpc as prefmpc_recipe
from prefmpc_plant.model import oscillating_masses

SMALL = ALConfig.flat(n_controllers=4, n_initial=6, n_pool=8, n_eval=3, iterations=2, horizon=8,
                 n_steps=10, strategies=("random", "qs"))  # fmt: skip


def _threads() -> set[int]:
    return {p["num_threads"] for p in ThreadpoolController().info() if p["user_api"] == "blas"}


def _recording(monkeypatch, module, name: str, seen: list[set[int]]) -> None:
    original = getattr(module, name)

    def recorded(*args, **kwargs):
        seen.append(_threads())
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, recorded)


def test_one_blas_thread_limits_every_blas_and_restores():
    with threadpool_limits(2, user_api="blas"):
        outside = _threads()  # {2}, or {1} where OpenBLAS was built for one core
        with one_blas_thread():
            assert _threads() == {1}
        assert _threads() == outside


def test_learning_and_batch_simulation_run_on_one_thread(monkeypatch):
    fits: list[set[int]] = []
    simulations: list[set[int]] = []
    _recording(monkeypatch, prefmpc_recipe, "fit_prefmpc", fits)
    _recording(monkeypatch, drive, "simulate_batch", simulations)
    plant = oscillating_masses()
    with threadpool_limits(2, user_api="blas"):
        a = run_direct(SMALL, plant, simulator=BatchSimulator(plant, SMALL.sizes.horizon))
        with one_blas_thread():
            b = run_direct(SMALL, plant, simulator=BatchSimulator(plant, SMALL.sizes.horizon))
    assert fits
    assert simulations
    assert all(s == {1} for s in fits + simulations)
    for name in SMALL.sizes.strategies:  # a caller's two threads give what one gives, to the bit
        for ha, hb in zip(a[name].history, b[name].history, strict=True):
            assert ha.theta.to_dict() == hb.theta.to_dict()
            assert np.array_equal(ha.eval_settling, hb.eval_settling)
