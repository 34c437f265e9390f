"""The MPC the labels support best: a search of theta on the label model's utility of runs.

The distilled cost (`recipes.fit_prefmpc`) is the quadratic cost that best reproduces the label
model's probabilities on the pool's pairs, the runs of ten random controllers. That is not the
same as the cost whose MPC gives the runs the label model likes best: a quadratic sigma is a
poor model of which of two runs a person prefers (`label_model`), so the cost that fits the
answers on slow random runs can still be a slow controller. The label model scores a single
run too, u(T) = -(profile(T) / scale) . w (P(T1 preferred over T2) = expit(u(T1) - u(T2))),
so the learner can ask it directly which MPC it prefers: this module searches the MPC's theta
for the largest mean u of its closed loops from the learner's own states, in the learner's
model of the plant (never the real plant, never an oracle quantity).

The search (cross-entropy method, Rubinstein 1999) scales the fitted Q and R by congruence,
Q' = S Q S with S = diag(exp(a / 2)) (for diagonal Q: each weight times exp(a_i)), with
|a_i| <= ``radius``; P is the DARE's of (Q', R') (or S P S for a learned terminal cost). Its
model of a closed loop is the input-clipped LQR of (Q', R') (the MPC with its DARE terminal
cost is that LQR wherever its input bounds are inactive), all candidates and states in one
vectorized rollout, the DAREs by the structure-preserving doubling algorithm (Chu et al.
2005) in one batch. The ``checked`` candidates the model ranks first, and the fit itself, are
then simulated exactly (the MPC's own box QPs, `trajectory.simulate_batch`). A larger budget
is not safer: 16 rounds of 32 settled every strategy about 0.1 step faster on seeds 0-19 and
100-119, but on the fresh seeds 20-39 only 0.02-0.10 faster, and one run (QS, 10% flipped
answers) ended with an MPC that leaves 19 of 200 test states unsettled: a wider search finds
more of the MPCs that a mistaken label model prefers (docs/results.md). It also made the 20-seed
experiment 1.2 times as long.

The returned theta is the candidate of largest exact mean utility gain over the fit (the mean
log-odds that a person prefers its run to the fit's from the same state) among those whose
runs the label model prefers with mean probability at least ``preference``, or the fit. The
default 0.5 only asks that the model prefer the candidate's runs as often as not; demanding
more (0.6, 0.7), or a lower confidence bound on the gain under the label model's Laplace
posterior, keeps the fit where a vague model (few or noisy labels, a large ridge) barely
prefers anything, and measured worse on seeds 100-119 (docs/results.md): where the fit is
poor, even a weakly preferred move is usually a better MPC.

The candidates are the checked ones and the incumbent, the theta the learner published last:
judged by the current label model like any other, it stays while no new theta is preferred to
it, so an answer (a flipped one, say) that moves the fit moves the MPC only if the model,
knowing that answer, prefers the move. Measured on seeds 100-119 (docs/results.md), keeping it
lowered the test settling of the 40-label strategies and removed most slow intermediate thetas.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.special import expit

from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.fit.candidate import Candidate
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.label_model import LabelModel
from prefmpc_learner.trajectory import simulate_batch
from prefmpc_mpc.stability import dare_terminal, normalized
from prefmpc_mpc.theta import Theta

__all__ = [
    "ExactRuns",
    "SearchResult",
    "SearchSettings",
    "clipped_lqr_profiles",
    "cross_entropy",
    "refine",
    "scaled_theta",
    "search_theta",
    "utility",
]

SDA_ITERATIONS = 60
"""Doubling steps at most (quadratic convergence: a dozen suffice for this plant's DAREs)."""
SDA_TOL = 1e-12
"""Relative change of the doubling iterate at which a DARE counts as solved."""
ELITE = 4
"""The elite of each round is the best 1 / ELITE of its population (at least two)."""
SD_MIN = 0.1
"""Smallest spread of the search distribution (in a), so it never collapses onto one point."""


@dataclass(frozen=True)
class SearchSettings:
    """``rounds`` x ``population`` candidates on the model, the ``checked`` best simulated
    exactly with the fit, log-scales within ``radius`` of the fit's, a candidate admissible
    when the label model prefers its runs to the fit's with mean probability ``preference``."""

    rounds: int
    population: int
    radius: float
    checked: int
    preference: float
    terminal: str

    @classmethod
    def of(cls, config: ALConfig) -> SearchSettings:
        search = config.search
        return cls(search.search_rounds, search.search_population, search.search_radius,
                   search.search_checked, search.search_preference,
                   config.fit.terminal)  # fmt: skip


class ExactRuns:
    """The profiles of the exact MPC runs of thetas from the search states ``x0s``, kept from
    one search to the next for the thetas that come back (the pick is the next search's
    incumbent; "full"'s chained searches share one fit). Thetas are matched by identity; a
    simulation is deterministic, so a kept profile is, to the bit, the one a new simulation
    would give."""

    def __init__(self, plant: Any, x0s: np.ndarray, layout: ProfileLayout, horizon: int) -> None:
        self.plant, self.layout, self.horizon = plant, layout, horizon
        self.x0s = np.array(x0s, dtype=float)
        self._C = np.asarray(plant.C, dtype=float)
        self._kept: list[tuple[Theta, np.ndarray]] = []

    def profiles(self, thetas: list[Theta]) -> list[np.ndarray]:
        """The profiles (`fit.features`) of the runs of each of ``thetas`` (S, P), simulated
        unless kept."""
        out = []
        for th in thetas:
            prof = next((p for t, p in self._kept if t is th), None)
            if prof is None:
                runs = simulate_batch(self.plant, th, self.x0s, self.layout.n_steps,
                                      horizon=self.horizon)  # fmt: skip
                prof = self.layout.of_trajectories(runs.trajectories, self._C)
                self._kept.append((th, prof))
            out.append(prof)
        return out

    def keep(self, thetas: list[Theta]) -> None:
        """Forget the profiles of every theta but ``thetas``."""
        self._kept = [(t, p) for t, p in self._kept if any(t is th for th in thetas)]


@dataclass(frozen=True, eq=False)
class SearchResult:
    """A search's ``theta``, the ``rivals`` it was preferred to (every other theta run
    exactly), the ``decision`` that made, as the profile differences of their runs minus the
    pick's, state by state (rows ordered by rival, then state), and what to ``report``."""

    theta: Theta
    rivals: tuple[Theta, ...]
    decision: np.ndarray
    report: dict[str, Any]


def utility(model: LabelModel, profiles: np.ndarray) -> np.ndarray:
    """u of each run of ``profiles`` (n, P): expit(u(T1) - u(T2)) = P(T1 preferred)."""
    return model.utility(profiles)


def _dare_batch(
    A: np.ndarray, B: np.ndarray, Qs: np.ndarray, Rs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(P (K, nx, nx), solved (K,)) of the DAREs of (A, B, Q_k, R_k) by doubling (one inverse of
    I + G H per step: the model's P only ranks candidates, the exact runs take the DARE's)."""
    K, nx = Qs.shape[0], A.shape[0]
    eye = np.eye(nx)
    Ak = np.broadcast_to(A, (K, nx, nx)).copy()
    Gk = B @ np.linalg.solve(Rs, np.broadcast_to(B.T, (K, *B.T.shape)))
    Hk = Qs.copy()
    solved = np.zeros(K, dtype=bool)
    for _ in range(SDA_ITERATIONS):
        W_inv = np.linalg.inv(eye + Gk @ Hk)
        WA = W_inv @ Ak
        At = np.swapaxes(Ak, 1, 2)
        H_next = Hk + At @ Hk @ WA
        Gk = Gk + Ak @ W_inv @ Gk @ At
        Ak = Ak @ WA
        change = np.abs(H_next - Hk).max(axis=(1, 2))
        Hk = H_next
        solved = change <= SDA_TOL * np.abs(Hk).max(axis=(1, 2))
        if solved.all():
            break
    return 0.5 * (Hk + np.swapaxes(Hk, 1, 2)), solved & np.isfinite(Hk).all(axis=(1, 2))


def clipped_lqr_profiles(
    plant: Any, Qs: np.ndarray, Rs: np.ndarray, x0s: np.ndarray, layout: ProfileLayout
) -> tuple[np.ndarray, np.ndarray]:
    """(profiles (K, S, P), ok (K,)): the ``layout`` profiles of the closed loops
    u = clip(K_k x) from every row of ``x0s`` (S, nx), K_k the LQR gain of (Q_k, R_k) on
    ``plant``, for ``layout.n_steps`` steps; ok False where the DARE was not solved (those
    profiles are meaningless).

    The K x S states are the columns of one (nx, K S) matrix, so the plant's products are one
    gemm per step and the K gains one broadcast product: a few large operations per step
    instead of many small batched ones (about 1.6 times faster at K = 16, S = 64). The outputs
    and inputs of every step are kept, (T, ny or nu, K S), and made profiles at the end."""
    A, B, C = (np.asarray(getattr(plant, m), dtype=float) for m in ("A", "B", "C"))
    u_lo, u_hi = (
        np.asarray(getattr(plant, m), dtype=float)[:, None, None] for m in ("u_min", "u_max")
    )
    n_steps = layout.n_steps
    P, ok = _dare_batch(A, B, Qs, Rs)
    BtP = B.T @ P
    gain = -np.linalg.solve(Rs + BtP @ B, BtP @ A)  # (K, nu, nx)
    gain[~ok] = 0.0
    (K, nu, nx), S = gain.shape, np.shape(x0s)[0]
    gain_t = np.ascontiguousarray(gain.transpose(1, 2, 0))[:, :, :, None]  # (nu, nx, K, 1)
    X = np.empty((nx, K * S))
    X.reshape(nx, K, S)[:] = np.asarray(x0s, dtype=float).T[:, None, :]
    X_next = np.empty_like(X)
    Y = np.empty((n_steps + 1, C.shape[0], K * S))
    U = np.empty((n_steps, nu, K * S))
    terms = np.empty((nu, nx, K, S))
    for t in range(n_steps + 1):
        np.matmul(C, X, out=Y[t])
        if t == n_steps:
            break
        np.multiply(gain_t, X.reshape(1, nx, K, S), out=terms)
        Ut = U[t].reshape(nu, K, S)
        terms.sum(axis=1, out=Ut)
        np.clip(Ut, u_lo, u_hi, out=Ut)
        np.matmul(A, X, out=X_next)
        X_next += B @ U[t]
        X, X_next = X_next, X
    profiles = layout.profiles(Y.transpose(2, 0, 1), U.transpose(2, 0, 1))
    return profiles.reshape(K, S, -1), ok


def scaled_theta(theta: Theta, a: np.ndarray, plant: Any, terminal: str) -> Theta:
    """theta with Q, R scaled by congruence with diag(exp(a / 2)), normalized, P from the DARE
    (or scaled likewise for a learned terminal cost)."""
    nx = theta.Q.shape[0]
    sx, su = np.exp(0.5 * a[:nx]), np.exp(0.5 * a[nx:])
    mats = normalized(sx[:, None] * theta.Q * sx, su[:, None] * theta.R * su,
                      sx[:, None] * theta.P * sx)  # fmt: skip
    assert mats is not None  # a positive definite theta scaled by exp(a) stays so
    Q, R, P = mats
    if terminal == "dare":
        P = dare_terminal(np.asarray(plant.A, float), np.asarray(plant.B, float), Q, R)
    return Theta(Q=Q, R=R, P=P)


def cross_entropy(
    score: Callable[[np.ndarray], np.ndarray],
    dim: int,
    settings: SearchSettings,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Every log-scale vector a the cross-entropy method tried (the origin first, then
    ``settings.rounds`` x ``settings.population`` within ``settings.radius``) and its
    ``score`` (a batch (K, dim) to (K,), larger is better)."""
    pop, elite = settings.population, max(2, settings.population // ELITE)
    mu, sd = np.zeros(dim), np.full(dim, settings.radius / 4.0)
    tried, scores = [np.zeros((1, dim))], [score(np.zeros((1, dim)))]
    for _ in range(settings.rounds):
        a = np.clip(mu + sd * rng.standard_normal((pop, dim)), -settings.radius, settings.radius)
        u = score(a)
        tried.append(a)
        scores.append(u)
        best = a[np.argsort(-u, kind="stable")[:elite]]
        mu, sd = best.mean(axis=0), np.maximum(best.std(axis=0), SD_MIN)
    return np.vstack(tried), np.concatenate(scores)


def search_theta(
    theta: Theta,
    model: LabelModel,
    runs: ExactRuns,
    settings: SearchSettings,
    rng: np.random.Generator,
    incumbent: Theta | None = None,
    anchors: Sequence[Theta] = (),
) -> SearchResult:
    """The theta of largest exact mean utility gain over ``theta`` among ``theta`` (gain 0),
    the search's best checked candidates, ``incumbent`` and ``anchors`` (thetas the person
    had, the C^0 controllers: with them the published MPC is never one the label model likes
    less than all of those) whose runs the label model prefers to the fit's with mean
    probability at least ``settings.preference`` (see the module docstring), from the states
    of ``runs``."""
    nx, nu = theta.Q.shape[0], theta.R.shape[0]
    plant, x0s = runs.plant, runs.x0s
    Q0, R0 = theta.Q, theta.R

    def model_utility(a: np.ndarray) -> np.ndarray:
        sx, su = np.exp(0.5 * a[:, :nx]), np.exp(0.5 * a[:, nx:])
        Qs = sx[:, :, None] * Q0[None] * sx[:, None, :]
        Rs = su[:, :, None] * R0[None] * su[:, None, :]
        prof, ok = clipped_lqr_profiles(plant, Qs, Rs, x0s, runs.layout)
        u = utility(model, prof.reshape(-1, prof.shape[2])).reshape(prof.shape[:2]).mean(axis=1)
        return np.where(ok, u, -np.inf)

    a_all, u_all = cross_entropy(model_utility, nx + nu, settings, rng)
    order = [0, *[int(i) for i in np.argsort(-u_all[1:], kind="stable")[: settings.checked] + 1]]
    thetas = [theta if i == 0 else scaled_theta(theta, a_all[i], plant, settings.terminal)
              for i in order]  # fmt: skip
    n_searched = len(thetas)
    if incumbent is not None:
        thetas.append(incumbent)
    thetas += list(anchors)
    profiles = runs.profiles(thetas)
    per_state = [utility(model, prof) for prof in profiles]
    diff = np.stack(per_state) - per_state[0]  # log-odds of each run against the fit's
    gain, preference = diff.mean(axis=1), expit(diff).mean(axis=1)
    admissible = np.where(preference >= settings.preference, gain, -np.inf)
    admissible[0] = 0.0
    pick = int(np.argmax(admissible))  # the first maximum: the fit on ties
    rivals = [j for j in range(len(thetas)) if j != pick]
    runs.keep([thetas[0], thetas[pick], *anchors])
    searched = pick < n_searched
    kind = (
        "fit"
        if pick == 0
        else "candidate"
        if searched
        else ("incumbent" if incumbent is not None and pick == n_searched else "anchor")
    )
    return SearchResult(thetas[pick], tuple(thetas[j] for j in rivals),
                        np.concatenate([profiles[j] - profiles[pick] for j in rivals]
                                       or [profiles[pick][:0]]), {
        "search_gain": float(gain[pick]),
        "search_preference": float(preference[pick]),
        "search_best_preference": float(preference[1 : len(order)].max(initial=0.5)),
        "search_candidates": int(a_all.shape[0]),
        "search_pick": pick,
        "search_max_log_scale": float(np.abs(a_all[order[pick]]).max()) if searched else 0.0,
        "search_kept_incumbent": kind == "incumbent",
        **({"search_pick_kind": kind} if anchors else {}),
    })  # fmt: skip


def refine(
    candidate: Candidate,
    config: ALConfig,
    runs: ExactRuns,
    rng: np.random.Generator,
    incumbent: Theta | None = None,
    anchors: Sequence[Theta] = (),
) -> Candidate:
    """``candidate`` with the theta of ``config.search.policy``: the search's from the states of
    ``runs`` (its report added to the fit's; ``incumbent`` the theta published last, if any;
    ``anchors`` the thetas that compete besides) for "search", unchanged for "fit"."""
    if config.search.policy != "search":
        return candidate
    if candidate.label_model is None:
        raise ValueError("policy='search' needs a candidate with a label model")
    found = search_theta(candidate.theta, candidate.label_model, runs,
                         SearchSettings.of(config), rng, incumbent, anchors)  # fmt: skip
    return replace(candidate, theta=found.theta, rivals=found.rivals, decision=found.decision,
                   fit={**candidate.fit, **found.report})  # fmt: skip
