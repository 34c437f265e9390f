"""Benchmark of `prefmpc_learner.fit.convex_fit` (eq:learn:prob, full PSD Q, R, P) vs CVXPY +
Clarabel.

Run ``.venv/bin/python bench/bench_fit.py [--quick]``. At 40 and 300 labels of the paper's
oscillating masses: one certified fit, and one AL iteration's fitting work (a K = 30
cross-validation batch, 5 folds x 6 rho, in one vmapped `fit_many` call, plus the final fit on
every label), each beside the same problems solved one by one by CVXPY + Clarabel in the same
run. Times are medians (the machine is shared); the worst certified relative gap and the
largest loss difference to Clarabel are printed with them.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cvxpy as cp
import numpy as np
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import Figure, median_time, table

from prefmpc_learner.fit.convex_fit import fit, fit_many
from prefmpc_learner.fit.surrogate import features
from prefmpc_learner.trajectory import Trajectory, simulate
from prefmpc_plant.model import plant_by_name

RHOS = np.logspace(-5, 0, 6)
FOLDS = 5


def dataset(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n pairs of saturated-LQR closed loops from shared x0, Bradley-Terry labels of a true cost."""
    rng = np.random.default_rng(seed)
    plant = plant_by_name()
    gains = []
    for _ in range(8):
        q, r = np.exp(rng.normal(size=plant.nx)), np.exp(rng.normal(size=plant.nu))
        P = scipy.linalg.solve_discrete_are(plant.A, plant.B, np.diag(q), np.diag(r))
        gains.append(np.linalg.solve(np.diag(r) + plant.B.T @ P @ plant.B, plant.B.T @ P @ plant.A))
    first: list[Trajectory] = []
    second: list[Trajectory] = []
    for x0 in plant.sample_x0(rng, n):
        i, j = rng.choice(len(gains), 2, replace=False)
        for K, out in ((gains[i], first), (gains[j], second)):
            law = lambda x, K=K: np.clip(-K @ x, plant.u_min, plant.u_max)  # noqa: E731
            out.append(simulate(plant, law, x0))
    fT, fS = features(first), features(second)
    Q = np.diag([1.0, 1, 1, 0.1, 0.1, 0.1])
    w = 100.0 * np.concatenate([Q.ravel(), 0.1 * np.eye(plant.nu).ravel(), Q.ravel()])
    y = (rng.random(n) < 1.0 / (1.0 + np.exp(-np.clip((fS - fT) @ w, -50, 50)))).astype(float)
    return fT, fS, y


def clarabel(fT, fS, y, s, rho, nx: int = 6, nu: int = 2) -> float:
    """One problem in CVXPY (exp cones, PSD cones), solved by Clarabel; returns its loss."""
    G = fS - fT
    keep = s > 0
    G, y, s = G[keep], y[keep], s[keep]
    offsets = np.cumsum([0, nx * nx, nu * nu, nx * nx])
    mats = [cp.Variable((m, m), PSD=True) for m in (nx, nu, nx)]
    z = sum(G[:, offsets[k] : offsets[k + 1]] @ cp.vec(M, order="C") for k, M in enumerate(mats))
    loss = cp.sum(cp.multiply(s, cp.logistic(z) - cp.multiply(y, z))) / s.sum()
    problem = cp.Problem(cp.Minimize(loss + rho * sum(cp.trace(M) for M in mats)))
    problem.solve(solver=cp.CLARABEL)
    return float(problem.value)


def bench(n: int, repeats: int) -> list[Figure]:
    fT, fS, y = dataset(n)
    folds = np.arange(n) % FOLDS
    W = np.repeat(np.array([folds != f for f in range(FOLDS)], dtype=float), RHOS.size, axis=0)
    R = np.tile(RHOS, FOLDS)
    ones = np.ones(n)

    t0 = time.perf_counter()
    fit(fT, fS, y)
    fit_many(fT, fS, y, W, R)
    compile_s = time.perf_counter() - t0
    single = fit(fT, fS, y)
    batch = fit_many(fT, fS, y, W, R)
    t_single = median_time(lambda: fit(fT, fS, y), repeats)
    t_iter = median_time(lambda: (fit_many(fT, fS, y, W, R), fit(fT, fS, y)), repeats)

    t0 = time.perf_counter()
    ref_single = clarabel(fT, fS, y, ones, 1e-4)
    c_single = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref_batch = [clarabel(fT, fS, y, s, r) for s, r in zip(W, R, strict=True)]
    ref_batch.append(ref_single)
    c_iter = time.perf_counter() - t0

    fits = [*batch, single]
    worst_gap = max(f.rel_gap for f in fits)
    worst_diff = max(abs(f.loss - r) for f, r in zip(fits, ref_batch, strict=True))
    iters = [f.iterations for f in batch]
    note = (
        f"worst certified rel. gap {worst_gap:.1e}, all converged "
        f"{all(f.converged for f in fits)}; |F - F_clarabel| <= {worst_diff:.1e}; "
        f"iterations {min(iters)}-{max(iters)} (the batch runs as long as its slowest); "
        f"first calls incl. compile {compile_s:.1f} s"
    )
    return [
        Figure(f"one certified fit, n={n}", t_single, "s", c_single, "CVXPY+Clarabel"),
        Figure(
            f"CV batch K=30 + final fit, n={n}",
            t_iter,
            "s",
            c_iter,
            "CVXPY+Clarabel, 31 solves",
            target=("<=", 0.2),
            note=note,
        ),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    figures = []
    for n in (40, 300):
        figures += bench(n, 3 if args.quick else 7)
    print(table(figures))


if __name__ == "__main__":
    main()
