"""The learner's model of the person's answers: a logistic regression on the runs' time profiles.

sigma_theta must be quadratic in the trajectory to be the MPC's cost, but as a model of which
of two runs a person prefers it is poor: it sums the states' and inputs' energy over time, so a
run that settles late but small and one that settles early but large look alike. On the pool's
held-out pairs of seeds 100-119 (`prefmpc_learner.studies.label_accuracy`; docs/method.md and
docs/results.md), at 40 labels it predicts 81% of the oracle's answers with log-loss 0.61; this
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

The profile is `fit.features.ProfileLayout`'s: the first model reads its "output" and "input"
blocks (the runs' total output and input energy per step); "components" in
`FitConfig.label_model` reads every block (each output and input alone, the input rate, the
overshoot), as one of several views (`View`) whose choice is the cross-validated
log-likelihood of the answers, with the first model's view among them: a taste that the
totals explain keeps today's model, one about a single output, the input's motion or crossing
the target finds the weights that tell it (`views_of`).

The monotone form (``monotone``: prefmpc's first default, "monotone" in `FitConfig.label_model`)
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
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.information import label_entropy

__all__ = [
    "COMPONENT_BOOSTS",
    "GRAD_TOL",
    "LabelModel",
    "View",
    "fit_label_model",
    "views_of",
]

GRAD_TOL = 1e-10
"""Gradient norm at which the Newton method stops (the loss is a sum over the labels)."""
COMPONENT_BOOSTS = (0.25, 1.0)
"""The prior strength of the component blocks against the totals in the "components" views:
their columns scaled by this (a ridge weight lam / boost^2 on their weights)."""


@dataclass(frozen=True, eq=False)
class View:
    """Which columns of the profile a model reads (``columns``), each multiplied by ``boost``
    after its scaling to [-1, 1] (a larger boost, a weaker prior on its weight)."""

    name: str
    columns: np.ndarray
    boost: np.ndarray


def views_of(layout: ProfileLayout, label_model: str) -> tuple[View, ...]:
    """The views a ``label_model`` ("profile", "monotone", "components") chooses among: the
    totals alone, and for "components" every block with the component blocks at each of
    `COMPONENT_BOOSTS`."""
    totals = layout.columns(("output", "input"))
    views = [View("totals", totals, np.ones(totals.size))]
    if label_model == "components":
        every = layout.columns(layout.blocks)
        extra = ~np.isin(every, totals)
        for boost in COMPONENT_BOOSTS:
            views.append(View(f"components@{boost:g}", every, np.where(extra, boost, 1.0)))
    return tuple(views)


@dataclass(frozen=True, eq=False)
class LabelModel:
    """A fitted label model: ``weights`` on the scaled profile differences of its ``view``'s
    columns (``columns``, divided by ``scale``), the ridge ``lam`` chosen, the view's CV
    log-likelihoods (per lam), every view's best (``view_cv_loglik``), the held-out
    log-likelihood of each label at the chosen view and lam (``cv_pointwise``: comparisons
    with another model of the same folds are paired), and the fit's certificate
    ``distance_bound`` >= ||w - w*|| (strong convexity with modulus lam)."""

    weights: np.ndarray
    scale: np.ndarray
    lam: float
    hessian: np.ndarray
    cv_loglik: tuple[float, ...]
    distance_bound: float
    columns: np.ndarray | None = None
    view: str = "totals"
    view_cv_loglik: tuple[float, ...] = ()
    cv_pointwise: np.ndarray | None = None

    def features(self, g: np.ndarray) -> np.ndarray:
        """The model's scaled features of profiles or profile differences ``g`` (..., P)."""
        g = np.asarray(g, dtype=float)
        return (g if self.columns is None else g[..., self.columns]) / self.scale

    def logit(self, g: np.ndarray) -> np.ndarray:
        """z with P(first preferred) = expit(z), for profile differences ``g`` (m, P)."""
        return self.features(g) @ self.weights

    def utility(self, profiles: np.ndarray) -> np.ndarray:
        """u of runs of ``profiles``: P(T1 preferred to T2) = expit(u(T1) - u(T2))."""
        return -self.features(profiles) @ self.weights

    def sample_logits(self, g: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, m) logits under ``n`` draws of the Laplace posterior N(w, H^-1) at the fit."""
        L = np.linalg.cholesky(np.linalg.inv(self.hessian))
        draws = self.weights + rng.standard_normal((n, self.weights.size)) @ L.T
        return draws @ self.features(g).T

    def expected_pool_entropy(self, g: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """Expected error reduction for this model (as `acquisitions.eer.expected_pool_entropy`
        for the cost fit): for each candidate c of ``g`` (m, P), E over y_c ~ expit(z_c) of
        the total label entropy of the ``target`` comparisons (profile differences; default
        the candidates themselves) after adding (c, y_c), the refit one Newton step from this
        optimum (exact for the quadratic model of the loss there)."""
        X = self.features(g)
        T = X if target is None else self.features(target)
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
            "label_model_view": self.view,
            "label_model_lam": self.lam,
            "label_model_cv_loglik": list(self.cv_loglik),
            "label_model_view_cv_loglik": list(self.view_cv_loglik),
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
    X: np.ndarray, y: np.ndarray, masks: np.ndarray, lams: np.ndarray, monotone: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every (training mask, lam) fit of the monotone model in one batched projected Newton
    call (`diagonal_fit`'s solver): the weights of the ``monotone`` columns >= 0, the others
    free (each the difference of two non-negative parts; the ridge makes one of them 0 at the
    optimum, so the penalty is lam/2 ||w||^2). Returns the weights (K, P) and distance bounds
    (K,)."""
    free = np.flatnonzero(~monotone)
    G = np.hstack([X, -X[:, free]])
    n_train = masks.sum(axis=1)
    rho = lams / (2.0 * n_train)  # the solver's objective is the mean loss + rho ||d||^2
    d, _, gap, _ = solve_nonnegative(G, y, masks, rho, ITERATIONS)
    w = d[:, : X.shape[1]].copy()
    w[:, free] -= d[:, X.shape[1] :]
    # gap bounds the mean objective's excess; its modulus is 2 rho, and ||dw|| <= sqrt(2) ||dd||
    return w, np.sqrt(2.0 * np.maximum(gap, 0.0) / rho)


def _view_scores(
    X: np.ndarray,
    y: np.ndarray,
    lams: np.ndarray,
    folds: np.ndarray,
    monotone: np.ndarray | None,
) -> tuple[list[float], np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The K-fold CV log-likelihood of each lam on features ``X``, each label's (lams x n),
    and (monotone) every fold's and the whole data's fits, (n_folds + 1) x lams rows, with
    their distance bounds."""
    k = int(folds.max()) + 1
    n_folds = k if k > 1 else 0
    W = dist = None
    if monotone is not None:
        masks = np.array([*(folds != f for f in range(n_folds)), np.ones(y.size, bool)], float)
        W, dist = _monotone_fits(X, y, np.repeat(masks, lams.size, axis=0),
                                 np.tile(lams, masks.shape[0]), monotone)  # fmt: skip
    scores = []
    point = np.zeros((lams.size, y.size))
    for j, lam in enumerate(lams):
        total = 0.0
        for f in range(n_folds):
            held = folds == f
            w = W[f * lams.size + j] if W is not None else _newton(X[~held], y[~held], lam)[0]
            z = X[held] @ w
            point[j, held] = y[held] * z - np.logaddexp(0.0, z)
            total += float(np.sum(point[j, held]))
        scores.append(total / y.size)
    return scores, point, W, dist


def fit_label_model(
    g: np.ndarray,
    y: np.ndarray,
    lams: Sequence[float],
    folds: np.ndarray,
    *,
    monotone: int | np.ndarray = 0,
    views: Sequence[View] | None = None,
) -> LabelModel:
    """The label model of labels ``y`` (1: first preferred; 0.5: tie) on profile differences
    ``g`` (n, P): for each of ``views`` (default: every column) and each lam of ``lams``, the
    K-fold cross-validated log-likelihood with fold ``folds[i]`` of label i; the best pair
    kept (ties: the earlier view, then the larger lam). ``monotone``: a mask of the columns of
    ``g`` whose weights are constrained >= 0 (an int k: the first k), so the model never
    prefers a run for being farther from the target at some step; 0: none."""
    g = np.asarray(g, dtype=float)
    y = np.asarray(y, dtype=float)
    if isinstance(monotone, (int, np.integer)):
        mono = np.arange(g.shape[1]) < monotone if monotone else None
    else:
        mono = np.asarray(monotone, dtype=bool)
    if views is None:
        every = np.arange(g.shape[1])
        views = (View("all", every, np.ones(every.size)),)
    lam_arr = np.asarray(lams, dtype=float)
    k = int(folds.max()) + 1
    n_folds = k if k > 1 else 0
    fitted = []
    for view in views:
        raw = np.abs(g[:, view.columns]).max(axis=0)
        scale = np.where(raw > 0.0, raw, 1.0) / view.boost
        X = g[:, view.columns] / scale
        vmono = None if mono is None else mono[view.columns]
        scores, point, W, dist = _view_scores(X, y, lam_arr, folds, vmono)
        fitted.append((view, scale, X, vmono, scores, W, dist, point))
    rounded = [np.round(f[4], 12) for f in fitted]
    v, best = max(
        ((v, j) for v in range(len(views)) for j in range(lam_arr.size)),
        key=lambda vj: (rounded[vj[0]][vj[1]], -vj[0], lam_arr[vj[1]]),
    )
    view, scale, X, vmono, scores, W, dist, point = fitted[v]
    lam = float(lam_arr[best])
    if W is not None and dist is not None:
        row = n_folds * lam_arr.size + best
        w, distance = W[row], float(dist[row])
        p = expit(X @ w)
        H = (X.T * (p * (1.0 - p))) @ X + lam * np.eye(X.shape[1])
    else:
        w, H, grad_norm = _newton(X, y, lam)
        distance = grad_norm / lam
    columns = None if view.columns.size == g.shape[1] and view.name == "all" else view.columns
    return LabelModel(w, scale, lam, H, tuple(scores), distance, columns, view.name,
                      tuple(max(f[4]) for f in fitted), point[best])  # fmt: skip
