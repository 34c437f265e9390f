"""The paper's fit of eq:learn:prob (Section 4): Adam then L-BFGS-B on the factors of Q, R, P,
from a random start or warm started from theta^{k-1} (`PreferenceSurrogate`)."""

from __future__ import annotations

import numpy as np

from prefmpc_learner.config.al_config import FitConfig
from prefmpc_learner.fit.candidate import Candidate
from prefmpc_learner.fit.surrogate import PreferenceSurrogate

__all__ = ["fit_paper", "paper_surrogate"]


def paper_surrogate(config: FitConfig) -> PreferenceSurrogate:
    """A fresh, unfitted surrogate with the paper recipe's training settings."""
    return PreferenceSurrogate(
        diagonal=config.diagonal,
        reg=config.reg,
        adam_steps=config.adam_steps,
        lr=config.lr,
        lbfgs_maxiter=config.lbfgs_maxiter,
    )


def fit_paper(
    config: FitConfig,
    fT: np.ndarray,
    fS: np.ndarray,
    y: np.ndarray,
    nu: int,
    *,
    warm: np.ndarray | None,
    rng: np.random.Generator,
) -> Candidate:
    """The paper's fit: Adam then L-BFGS-B from a random start (``warm`` None) or from ``warm``."""
    model = paper_surrogate(config)
    if warm is None:
        model.fit(fT, fS, y, key=rng, nu=nu)
    else:
        model.fit(fT, fS, y, init=warm, nu=nu)
    return Candidate(
        theta=model.theta_,
        weights=model.weights_,
        loss=float(model.loss_),
        params=model.params_,
        fit={"recipe": "paper", "rho": config.reg, "lbfgs_iterations": model.n_iter_},
    )
