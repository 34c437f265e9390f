"""Information measures of labels from their logits: a label's entropy and BALD.

Shared by the label model's expected error reduction (`fit.label_model`), the cost fit's
(`loop.acquisitions.eer`) and the posterior-based scores (`loop.acquisitions.bald`,
`loop.qs_states.uncertain`). Stable for any |z|: entropies are taken from z directly.
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit, xlogy

__all__ = ["bald", "label_entropy"]


def label_entropy(Z: np.ndarray) -> np.ndarray:
    """H(expit(z)) = softplus(z) - z expit(z), elementwise: a label's entropy from its logit,
    without log(0) at any |z|."""
    return np.logaddexp(0.0, Z) - Z * expit(Z)


def bald(Z: np.ndarray) -> np.ndarray:
    """Expected information gain of each candidate's label about theta (BALD, Houlsby et al.
    2011): H(mean_e p_e) - mean_e H(p_e), with p_e = expit(z_e) under posterior sample e.

    ``Z`` (E, nc): z = sigma(T2) - sigma(T1) of every candidate under every sample. Entropies
    are taken from z directly (stable for any |z|). Returns (nc,) values in [0, log 2].
    """
    Z = np.asarray(Z, dtype=float)
    mean_p = expit(Z).mean(axis=0)
    h_each = label_entropy(Z).mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h_mean = -(xlogy(mean_p, mean_p) + xlogy(1.0 - mean_p, 1.0 - mean_p))
    return np.maximum(h_mean - h_each, 0.0)
