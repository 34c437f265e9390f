"""prefmpc's fit: one certified fit of the convex problem in (Q, R, P) (`diagonal_fit` or
`convex_fit`), rho scaled to the labelled features or chosen by the cross-validated
log-likelihood; with a label model (prefmpc's default) the labels train
`prefmpc_learner.fit.label_model` first and the cost is distilled from that model's
probabilities on every simulated pair, labelled or not. The MPC gets `stabilizing_theta` of
the fit (normalized, Q and R floored, DARE terminal cost); nothing but the labels decides.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.special import expit

from prefmpc_learner.config.al_config import FitConfig
from prefmpc_learner.fit import convex_fit, diagonal_fit
from prefmpc_learner.fit.candidate import Candidate
from prefmpc_learner.fit.convex_fit import log_likelihood
from prefmpc_learner.fit.diagonal_fit import diagonal_columns_of_width
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.label_model import fit_label_model, views_of
from prefmpc_mpc.stability import normalized, stabilizing_theta

__all__ = ["FLOOR_MIN", "cv_folds", "fit_prefmpc", "scaled_rho"]

FLOOR_MIN = 1e-3
"""Smallest floor of Q and R (relative to their mean eigenvalue) given to the MPC."""


def cv_folds(n: int, k: int) -> np.ndarray:
    """Fold of each of n labelled pairs (in label order): i mod k, so every fold is non-empty."""
    return np.arange(n) % max(1, min(k, n))


def _fit_many(
    config: FitConfig,
    fT: np.ndarray,
    fS: np.ndarray,
    y: np.ndarray,
    weights: np.ndarray,
    rho: npt.ArrayLike,
    nu: int,
) -> list:
    """The certified solver of the configured problem: `diagonal_fit` for diagonal matrices with
    the ridge penalty, `convex_fit` (PSD blocks, trace penalty) otherwise."""
    if config.penalty == "ridge":
        return diagonal_fit.fit_many(fT, fS, y, weights, rho, nu=nu)
    return convex_fit.fit_many(fT, fS, y, weights, rho, diagonal=config.matrices == "diagonal",
                               nu=nu)  # fmt: skip


def scaled_rho(config: FitConfig, fT: np.ndarray, fS: np.ndarray, nu: int) -> float:
    """rho of the "scaled" rule: ``rho_scale`` x m2 (ridge) or x sqrt(m2) (trace), m2 the mean
    squared difference of the labelled pairs' diagonal features.

    Rescaling the states' or inputs' units by a scales the features by a^2 and the minimiser by
    1/a^2; this rho scales with it, so the fitted theta does not depend on the units.
    """
    cols = diagonal_columns_of_width(fT.shape[1], nu)
    m2 = float(np.mean((fS[:, cols] - fT[:, cols]) ** 2))
    scale = m2 if config.penalty == "ridge" else np.sqrt(m2)
    return config.rho_scale * max(scale, np.finfo(float).tiny)


def _rho_by_cv(
    config: FitConfig, fT: np.ndarray, fS: np.ndarray, y: np.ndarray, nu: int
) -> tuple[float, Any, list, dict]:
    """rho maximizing the K-fold CV log-likelihood over ``rho_grid`` (ties: the larger rho);
    every fit of the grid (K folds and all labels, every rho) in one batched call. Returns rho,
    the fit on every label at it, all fits, and what to report."""
    n = y.shape[0]
    grid = np.asarray(config.rho_grid, dtype=float)
    folds = cv_folds(n, config.cv_folds)
    k = int(folds.max()) + 1
    masks = [folds != f for f in range(k)] if k > 1 else []
    weights = np.array([*masks, np.ones(n, bool)], dtype=float)
    fits = _fit_many(config, fT, fS, y, np.repeat(weights, grid.size, axis=0),
                     np.tile(grid, weights.shape[0]), nu)  # fmt: skip
    score = np.zeros(grid.size)
    for f in range(len(masks)):
        held = folds == f
        for j in range(grid.size):
            fold_fit = fits[f * grid.size + j]
            score[j] += log_likelihood(fold_fit, fT[held], fS[held], y[held], mean=False) / n
    rounded = score.round(12)  # the values round(score[j], 12) gives, as one array
    best = max(range(grid.size), key=lambda j: (rounded[j], grid[j]))
    return (
        float(grid[best]),
        fits[len(masks) * grid.size + best],
        fits,
        {"cv_loglik": [float(v) for v in score]},
    )


def cost_cv_pointwise(
    config: FitConfig, fT: np.ndarray, fS: np.ndarray, y: np.ndarray, nu: int
) -> np.ndarray | None:
    """The K-fold CV log-likelihood of each label under the quadratic cost itself (sigma_theta,
    at the `scaled_rho` of the labelled pairs), with the folds the label model is chosen on
    (`cv_folds`); None with fewer than two folds."""
    n = y.shape[0]
    folds = cv_folds(n, config.cv_folds)
    k = int(folds.max()) + 1
    if k < 2:
        return None
    masks = np.array([folds != f for f in range(k)], dtype=float)
    fits = _fit_many(config, fT, fS, y, masks, scaled_rho(config, fT, fS, nu), nu)
    point = np.zeros(n)
    for f, fit in enumerate(fits):
        held = folds == f
        z = (fS[held] - fT[held]) @ fit.w
        point[held] = y[held] * z - np.logaddexp(0.0, z)
    return point


def cost_predicts_better(profile: np.ndarray | None, cost: np.ndarray | None) -> bool:
    """Whether the cost's held-out log-likelihoods beat the label model's by more than one
    standard error of their paired mean difference: the label model stays unless the answers
    show otherwise (a tie, or a lead within the noise of a few labels, keeps it)."""
    if profile is None or cost is None or cost.size < 2:
        return False
    d = cost - profile
    return bool(d.mean() > d.std(ddof=1) / np.sqrt(d.size))


def fit_prefmpc(
    config: FitConfig,
    fT: np.ndarray,
    fS: np.ndarray,
    y: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    *,
    layout: ProfileLayout,
    rng: np.random.Generator,
    posterior: bool = False,
    profiles: np.ndarray | None = None,
    unlabelled: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Candidate:
    """prefmpc's fit: the certified fit on every label at rho from ``config.rho_rule``.

    With a ``config.label_model`` ("profile", "monotone", "components") the labels ``y``
    first train it on ``profiles`` (the labelled pairs' profile differences in ``layout``),
    and the
    rows fitted below are the labelled pairs and ``unlabelled`` (phi of first runs, phi of
    second runs, profile differences), each with the model's probability as its label; n is
    then their number. Without a label model both are ignored. "either" fits the monotone
    model and compares its CV log-likelihood with the cost's own (`cost_cv_pointwise`, the
    same folds): where the cost predicts the held-out answers better by more than one standard
    error (`cost_predicts_better`) the label model is dropped
    and the cost is fitted to the labels alone (``fit["answers_model"]`` says which).

    "scaled" (the default, `scaled_rho`) costs one fit; "cv" fits the whole grid. Measured on
    held-out states (docs/results.md), the CV log-likelihood picks too large a rho at 20-40
    labels: it rewards calibrated probabilities, which a shrunken, nearly uninformative
    direction gives, while the MPC uses only the direction of the fit. The MPC gets
    `stabilizing_theta` with the floor ``floor_labels / n`` (at least `FLOOR_MIN`): a
    scale-free lower bound on Q and R that fades as labels accumulate. With ``posterior`` or
    ``config.bagging`` a bootstrap ensemble
    (``config.ensemble`` multinomial reweightings from ``rng``) of certified fits at rho is made:
    the posterior (BALD), and with bagging the MPC's (Q, R, P), the mean of the members'
    `normalized` matrices, so a direction the labels leave unidentified stays penalized.
    Otherwise ``rng`` is not used. The acquisition's ``weights`` are the fit on every label.
    """
    nu = B.shape[1]
    label_model = None
    chosen: dict[str, Any] = {}
    if config.label_model != "none":
        if profiles is None:
            raise ValueError("a label model needs the labelled pairs' profiles")
        monotone = layout.monotone(layout.blocks) if config.label_model != "profile" else 0
        label_model = fit_label_model(profiles, y, config.label_lams,
                                      cv_folds(y.shape[0], config.cv_folds), monotone=monotone,
                                      views=views_of(layout, config.label_model))  # fmt: skip
        if config.label_model == "either":
            cost = cost_cv_pointwise(config, fT, fS, y, nu)
            better = cost_predicts_better(label_model.cv_pointwise, cost)
            chosen = {
                "answers_model": "cost" if better else "profile",
                "answers_model_cv_loglik": {
                    "profile": max(label_model.cv_loglik),
                    "cost": None if cost is None else float(cost.mean()),
                },
            }
            if better:  # the labels alone, as without a label model
                label_model = None
    if label_model is not None:
        assert profiles is not None  # a label model is fitted on them, above
        posterior = False  # a label model's posterior is its own (Laplace)
        if unlabelled is not None:
            fT, fS = np.vstack([fT, unlabelled[0]]), np.vstack([fS, unlabelled[1]])
            profiles = np.vstack([profiles, unlabelled[2]])
        y = expit(label_model.logit(profiles))
    n = y.shape[0]
    counts = np.zeros((0, n))
    if posterior or config.bagging:
        counts = rng.multinomial(n, np.full(n, 1.0 / n), size=config.ensemble).astype(float)
    if config.rho_rule == "cv":
        rho, final, fits, report = _rho_by_cv(config, fT, fS, y, nu)
        boot = _fit_many(config, fT, fS, y, counts, rho, nu) if counts.size else []
        fits = [*fits, *boot]
    else:  # the fit on every label and its bootstrap ensemble in one call
        rho = scaled_rho(config, fT, fS, nu)
        fits = _fit_many(config, fT, fS, y, np.vstack([np.ones((1, n)), counts]), rho, nu)
        final, boot, report = fits[0], fits[1:], {}
    ensemble = np.stack([b.w for b in boot]) if posterior else None
    Q, R, P = final.Q, final.R, final.P
    if config.bagging:  # a member that learned nothing counts as zeros: no opinion
        zeros = (np.zeros_like(final.Q), np.zeros_like(final.R), np.zeros_like(final.P))
        members = [normalized(b.Q, b.R, b.P) or zeros for b in boot]
        Q, R, P = (sum(m[i] for m in members) / len(members) for i in range(3))
    floor = max(FLOOR_MIN, config.floor_labels / n)
    theta = stabilizing_theta(A, B, Q, R, P, floor=floor,
                              terminal=config.terminal)  # fmt: skip
    return Candidate(
        theta=theta,
        weights=np.asarray(final.w, dtype=float),
        loss=float(final.loss),
        ensemble=ensemble,
        label_model=label_model,
        fit={
            "recipe": "prefmpc",
            "rho_rule": config.rho_rule,
            "rho": rho,
            "floor": floor,
            "bagged": bool(config.bagging),
            **report,
            "rel_gap": float(final.rel_gap),
            "worst_rel_gap": max(float(f.rel_gap) for f in fits),
            "n_fits": len(fits),
            "n_rows": n,
            **(label_model.report() if label_model is not None else {}),
            **chosen,
        },
    )
