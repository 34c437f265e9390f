"""The learner's model of the person's answers: a logistic regression on the runs' time profiles.

sigma_theta must be quadratic in the trajectory to be the MPC's cost, but as a model of which
of two runs a person prefers it is poor: it sums the states' and inputs' energy over time, so a
run that settles late but small and one that settles early but large look alike. On the pool's
held-out pairs of seeds 100-119 (`prefmpc_learner.studies.label_accuracy`; README, "Model and method
choices"), at 40 labels it predicts 81% of the oracle's answers with log-loss 0.61; this
model, on the logarithm of the output's and the input's energy at every step, 85% with
log-loss 0.37. The prefmpc
recipe therefore learns in two steps (`prefmpc_learner.fit.recipes.fit_prefmpc`): this model from
the labels, then the MPC cost from this model's probabilities on every pair the learner has
simulated, labelled or not (distillation; a pair it never asked about still carries the
model's graded opinion).

The model: P(first run preferred) = expit(g . w), g = profile(second) - profile(first),
columns scaled by their largest |g| on the labelled pairs, ridge (lam / 2) ||w||^2, lam chosen
from ``lams`` by the K-fold cross-validated log-likelihood of the labels (the probabilities
are what the cost fit receives, so their calibration is the criterion). The fit is a damped
Newton method to a gradient norm of at most ``GRAD_TOL``; strong convexity bounds the distance
to the unique optimum by |grad| / lam, reported as ``distance_bound``.

The monotone form (``monotone``: prefmpc's default, "monotone" in `ALConfig.label_model`)
constrains the output weights >= 0: a run that is closer to the target at a step is never
dispreferred for it. Unconstrained, 15% of the output weights came out negative on seeds
100-119 (20 and 40 labels, 10% flipped), which the policy search (`policy_search`) can exploit
by making runs worse at those steps; the constraint costs nothing in accuracy there
(`label_accuracy --flip 0.1`: 85.3% / 84.6% of the held-out answers at 20 / 40 labels against
84.8% / 83.9%, log-loss 0.479 / 0.434 against 0.481 / 0.436). It is solved, every CV
fold and lam at once, by `diagonal_fit`'s projected Newton method (the inputs' free weights
as differences of two non-negative parts), certified by its strong-convexity gap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from prefmpc_learner.fit.diagonal_fit import ITERATIONS, solve_nonnegative
from prefmpc_learner.fit.information import label_entropy
from prefmpc_learner.trajectory import Trajectory

__all__ = ["GRAD_TOL", "PROFILE_FLOOR", "LabelModel", "fit_label_model", "profile"]

PROFILE_FLOOR = 1e-12
"""Added to the energies before the logarithm: an output or input below 1e-6 (in its units)
counts as zero, so an exactly settled run gives finite features."""
GRAD_TOL = 1e-10
"""Gradient norm at which the Newton method stops (the loss is a sum over the labels)."""


def profile(trajs: Sequence[Trajectory], C: np.ndarray) -> np.ndarray:
    """(n, 2N + 1): log(||C x_t||^2 + floor) for t = 0..N, then log(||u_t||^2 + floor) for
    t = 0..N-1: what a person sees on the run's plot, step by step."""
    y = np.stack([t.x for t in trajs]) @ np.asarray(C, dtype=float).T
    u = np.stack([t.u for t in trajs])
    energy = np.concatenate([np.sum(y * y, axis=2), np.sum(u * u, axis=2)], axis=1)
    return np.log(energy + PROFILE_FLOOR)


@dataclass(frozen=True, eq=False)
class LabelModel:
    """A fitted label model: ``weights`` on the scaled profile differences, their ``scale``,
    the ridge ``lam`` chosen, its CV log-likelihoods, and the fit's certificate
    ``distance_bound`` >= ||w - w*|| (strong convexity with modulus lam)."""

    weights: np.ndarray
    scale: np.ndarray
    lam: float
    hessian: np.ndarray
    cv_loglik: tuple[float, ...]
    distance_bound: float

    def logit(self, g: np.ndarray) -> np.ndarray:
        """z with P(first preferred) = expit(z), for profile differences ``g`` (m, P)."""
        return (np.asarray(g, dtype=float) / self.scale) @ self.weights

    def sample_logits(self, g: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, m) logits under ``n`` draws of the Laplace posterior N(w, H^-1) at the fit."""
        L = np.linalg.cholesky(np.linalg.inv(self.hessian))
        draws = self.weights + rng.standard_normal((n, self.weights.size)) @ L.T
        return draws @ (np.asarray(g, dtype=float) / self.scale).T

    def expected_pool_entropy(self, g: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """Expected error reduction for this model (as `recipes.expected_pool_entropy` for the
        cost fit): for each candidate c of ``g`` (m, P), E over y_c ~ expit(z_c) of the total
        label entropy of the ``target`` comparisons (profile differences; default the
        candidates themselves) after adding (c, y_c), the refit one Newton step from this
        optimum (exact for the quadratic model of the loss there)."""
        X = np.asarray(g, dtype=float) / self.scale
        T = X if target is None else np.asarray(target, dtype=float) / self.scale
        p = expit(X @ self.weights)
        # (H + a x x')^-1 x = H^-1 x / (1 + a x' H^-1 x) (Sherman-Morrison), a = p (1 - p)
        Hx = np.linalg.solve(self.hessian, X.T).T
        direction = Hx / (1.0 + p * (1.0 - p) * np.einsum("ci,ci->c", X, Hx))[:, None]
        score = np.zeros(X.shape[0])
        for label, prob in ((1.0, p), (0.0, 1.0 - p)):
            step = (p - label)[:, None] * direction
            score += prob * label_entropy((self.weights - step) @ T.T).sum(axis=1)
        return score

    def report(self) -> dict[str, object]:
        return {
            "label_model_lam": self.lam,
            "label_model_cv_loglik": list(self.cv_loglik),
            "label_model_distance_bound": self.distance_bound,
        }


def _newton(X: np.ndarray, y: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray, float]:
    """argmin sum_i softplus(z_i) - y_i z_i + lam/2 ||w||^2, z = X w: w, the Hessian, |grad|."""
    w = np.zeros(X.shape[1])
    eye = np.eye(X.shape[1])

    def loss(v: np.ndarray) -> tuple[float, np.ndarray]:
        z = X @ v
        return float(np.sum(np.logaddexp(0.0, z) - y * z) + 0.5 * lam * v @ v), z

    f0, z = loss(w)
    for _ in range(200):
        p = expit(z)
        grad = X.T @ (p - y) + lam * w
        H = (X.T * (p * (1.0 - p))) @ X + lam * eye
        if np.linalg.norm(grad) <= GRAD_TOL:
            return w, H, float(np.linalg.norm(grad))
        step = np.linalg.solve(H, grad)
        t, slope = 1.0, float(grad @ step)
        # Armijo on the loss, unless the predicted decrease is below the loss's rounding: then
        # Newton is in its quadratic phase and the full step is taken
        if slope > 1e-12 * max(1.0, abs(f0)):
            f1, z1 = loss(w - t * step)
            while f1 > f0 - 0.25 * t * slope and t > 1e-12:
                t *= 0.5
                f1, z1 = loss(w - t * step)
            w, f0, z = w - t * step, f1, z1
        else:
            w = w - step
            f0, z = loss(w)
    p = expit(z)
    H = (X.T * (p * (1.0 - p))) @ X + lam * eye
    return w, H, float(np.linalg.norm(X.T @ (p - y) + lam * w))


def _monotone_fits(
    X: np.ndarray, y: np.ndarray, masks: np.ndarray, lams: np.ndarray, n_out: int
) -> tuple[np.ndarray, np.ndarray]:
    """Every (training mask, lam) fit of the monotone model in one batched projected Newton
    call (`diagonal_fit`'s solver): the first ``n_out`` weights >= 0, the others free (each
    the difference of two non-negative parts; the ridge makes one of them 0 at the optimum, so
    the penalty is lam/2 ||w||^2). Returns the weights (K, P) and distance bounds (K,)."""
    G = np.hstack([X, -X[:, n_out:]])
    n_train = masks.sum(axis=1)
    rho = lams / (2.0 * n_train)  # the solver's objective is the mean loss + rho ||d||^2
    d, _, gap, _ = solve_nonnegative(G, y, masks, rho, ITERATIONS)
    w = d[:, : X.shape[1]].copy()
    w[:, n_out:] -= d[:, X.shape[1] :]
    # gap bounds the mean objective's excess; its modulus is 2 rho, and ||dw|| <= sqrt(2) ||dd||
    return w, np.sqrt(2.0 * np.maximum(gap, 0.0) / rho)


def fit_label_model(
    g: np.ndarray,
    y: np.ndarray,
    lams: Sequence[float],
    folds: np.ndarray,
    *,
    monotone: int = 0,
) -> LabelModel:
    """The label model of labels ``y`` (1: first preferred; 0.5: tie) on profile differences
    ``g`` (n, P), ``lam`` by the CV log-likelihood over ``lams`` with fold ``folds[i]`` of
    label i (ties: the larger lam). ``monotone`` > 0: the first that many weights (the
    outputs' steps) are constrained >= 0, so the model never prefers a run for being farther
    from the target at some step."""
    g = np.asarray(g, dtype=float)
    y = np.asarray(y, dtype=float)
    scale = np.abs(g).max(axis=0)
    scale = np.where(scale > 0.0, scale, 1.0)
    X = g / scale
    k = int(folds.max()) + 1
    n_folds = k if k > 1 else 0
    lam_arr = np.asarray(lams, dtype=float)
    if monotone:
        masks = np.array([*(folds != f for f in range(n_folds)), np.ones(y.size, bool)], float)
        W, dist = _monotone_fits(X, y, np.repeat(masks, lam_arr.size, axis=0),
                                 np.tile(lam_arr, masks.shape[0]), monotone)  # fmt: skip
    scores = []
    for j, lam in enumerate(lams):
        total = 0.0
        for f in range(n_folds):
            held = folds == f
            w = W[f * lam_arr.size + j] if monotone else _newton(X[~held], y[~held], lam)[0]
            z = X[held] @ w
            total += float(np.sum(y[held] * z - np.logaddexp(0.0, z)))
        scores.append(total / y.size)
    rounded = np.round(scores, 12)
    best = max(range(len(lams)), key=lambda j: (rounded[j], lams[j]))
    lam = float(lams[best])
    if monotone:
        w, distance = W[n_folds * lam_arr.size + best], float(dist[n_folds * lam_arr.size + best])
        p = expit(X @ w)
        H = (X.T * (p * (1.0 - p))) @ X + lam * np.eye(X.shape[1])
    else:
        w, H, grad_norm = _newton(X, y, lam)
        distance = grad_norm / lam
    return LabelModel(w, scale, lam, H, tuple(scores), distance)
