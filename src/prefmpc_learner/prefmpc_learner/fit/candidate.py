"""`Candidate`: one fitted theta of an AL iteration, with what the scores and the record need."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from prefmpc_learner.fit.label_model import LabelModel
from prefmpc_mpc.theta import Theta

__all__ = ["Candidate"]


@dataclass(frozen=True, eq=False)
class Candidate:
    """One fitted theta of an iteration.

    ``theta`` is what the MPC receives, ``weights`` the surrogate's w = (vec Q, vec R, vec P)
    (sigma = phi . w, for the acquisition), ``ensemble`` an (E, F) posterior sample of w or
    None, ``params`` the warm start of the next paper fit, ``label_model`` the model of the
    answers the cost was distilled from (or None), ``rivals`` the thetas the policy search
    preferred ``theta`` to and ``decision`` the profile differences it decided by
    (`policy_search.SearchResult`; none without a search), ``fit`` what to report.
    """

    theta: Theta
    weights: np.ndarray
    loss: float
    params: np.ndarray | None = None
    ensemble: np.ndarray | None = None
    label_model: LabelModel | None = None
    rivals: tuple[Theta, ...] = ()
    decision: np.ndarray | None = None
    fit: dict[str, Any] = field(default_factory=dict)
