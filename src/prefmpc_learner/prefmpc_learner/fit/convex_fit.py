"""Certified convex fit of the preference surrogate (eq:learn:prob): primal-dual interior point.

Why: eq:learn:prob over the Cholesky factors (`surrogate`) is non-convex and its local solver
stops far from the optimum, so the fitted theta depends on the random start. In w = (Q, R, P)
the same problem is convex: sigma_theta(T) = phi(T) . w is linear (eq:quad_cost), the log-loss
is convex in z = sigma(S) - sigma(T), and the factor regularizer rho ||L||^2 equals
rho (tr Q + tr R + tr P), linear on the PSD cone. With sample weights s_l >= 0 (0 = left out,
integers = bootstrap counts) and soft labels y_l in [0, 1] (1 = T_l preferred, 0.5 a tie):

    minimize_w  F(w) = (1/sum s) sum_l s_l (softplus(z_l) - y_l z_l) + rho (tr Q + tr R + tr P)
    subject to  Q, R, P PSD,    z_l = g_l . w,  g_l = phi(S_l) - phi(T_l)

(softplus(z) - y z is the cross-entropy -y log sigmoid(z) - (1 - y) log sigmoid(-z) of
`surrogate.objective`). The unknowns are the symmetric coordinates v of the blocks (lower
triangle, row-major, as `surrogate`): 45 for nx = 6, nu = 2 (14 if diagonal).

Method: primal-dual path following with Nesterov-Todd scaling and Mehrotra's predictor-corrector
on the central path grad F(v) = S, M_b S_b = mu I (S_b the dual blocks), to the central point at
mu_f = gap_tol / nu (nu = sum of the block sizes). Each Newton system (d x d) is solved in the
NT-scaled coordinates, where the cone part is a constant diagonal (no ill-conditioning as M
nears the boundary); a backtracking line search on the barrier merit F - mu log det M handles
the nonlinearity of the log-loss. The last iterations are plain Newton steps on the central-path
equations at mu_f, converged to rounding. That point is unique (the barrier is strictly convex):
the fit is a function of the data alone, whatever the start or the row order, even where the
optimum is not unique (it tends to the analytic centre of the optimal face as gap_tol -> 0).
Measured: ~8-25 iterations, versus ~50 for a primal log-barrier method (Newton on
t F - sum log det M_b with t growing geometrically) whose Newton steps after each increase of t
are cut to ~1/growth by the boundary.

JAX, float64, jitted and vmapped over problems that share the rows G and labels but differ in
weights and rho (`fit_many`: cross-validation folds x rho grid, bootstrap ensembles); rows are
padded with zero weights to power-of-two capacities (`surrogate.capacity`), so changing n within
a bucket reuses the compiled code (see `trace_counts`).

Certificate (Fenchel duality of min f(Gw) + rho c.w + I_K(w)): any p in [0, 1]^n with
S(p) = rho I + G'u PSD blockwise, u_l = s_l (p_l - y_l) / sum s, gives the dual value
D(p) = -(1/sum s) sum_l s_l h(p_l), h(p) = p log p + (1 - p) log(1 - p) (the y z term of the
loss only shifts u), and F(w) - F* <= F(w) - D(p)
= (1/sum s) sum_l s_l KL(p_l || sigmoid(z_l)) + sum_b <S_b(p), M_b> (both terms >= 0). With
p = sigmoid(z), S is the gradient of F and the gap is the complementarity sum_b <S_b, M_b>;
if some S_b is indefinite, p = beta sigmoid(z) + (1 - beta) y (still in [0, 1]) with the largest
beta in (0, 1] that makes S(p) = (1 - beta) rho I + beta grad F PSD. The bound is rigorous up to
floating-point rounding (~1e-15 relative). At the returned point, gap = nu mu_f = gap_tol.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence
from functools import partial
from typing import NamedTuple, TypeAlias

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

from prefmpc_learner.fit import surrogate
from prefmpc_learner.fit.surrogate import capacity
from prefmpc_mpc.theta import Theta

Init: TypeAlias = "Theta | Sequence[npt.ArrayLike]"  # a start: a Theta or its (Q, R, P)

__all__ = [
    "CERTIFIED_REL_GAP",
    "GAP_TOL",
    "ConvexFit",
    "Model",
    "fit",
    "fit_many",
    "fit_rows",
    "log_likelihood",
    "model_for",
    "trace_counts",
]

GAP_TOL = 1e-8
"""Default duality gap of the returned central-path point (nu mu_f); certified <= 1e-6."""
CERTIFIED_REL_GAP = 1e-6
"""A fit is ``converged`` when its certified relative gap is at most this."""
MAX_ITER = 200
"""Iterations at most per problem (measured: 7-30 typically, < 100 on hard cases)."""
RESIDUAL_FLOOR = 0.01
"""mu is kept >= RESIDUAL_FLOOR |r|^2 / nu (r: the NT-scaled dual residual grad F - S).

Reducing mu faster than the residual leaves the iterates badly centred and the steps tiny
(measured: stalls on a few small-rho, few-row problems without it; 0.1 and 1 are slower)."""

_TRACES: collections.Counter = collections.Counter()


def trace_counts() -> dict[str, int]:
    """How many times each jitted function of this module was traced (= compiled), by name."""
    return dict(_TRACES)


class Model(NamedTuple):
    """Static structure of w (hashable: a jit static argument).

    ``diagonal``: diagonal Q, R, P only. ``terminal=False``: P fixed to 0 (the x_N term dropped).
    """

    nx: int
    nu: int
    diagonal: bool = False
    terminal: bool = True

    @property
    def block_sizes(self) -> tuple[int, ...]:
        """Sizes of the blocks that are variables, in the order Q, R[, P]."""
        return (self.nx, self.nu, self.nx) if self.terminal else (self.nx, self.nu)

    @property
    def n_features(self) -> int:
        return 2 * self.nx * self.nx + self.nu * self.nu

    @property
    def barrier_parameter(self) -> int:
        """nu of the barrier: the central-path gap at t is nu / t."""
        return sum(self.block_sizes)

    def coords(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the coordinates of an m x m block (lower triangle, row-major)."""
        return (np.arange(m), np.arange(m)) if self.diagonal else np.tril_indices(m)

    @property
    def n_coords(self) -> int:
        return sum(self.coords(m)[0].size for m in self.block_sizes)


class _Block(NamedTuple):
    m: int  # block size
    lo: int  # first coordinate in v
    hi: int  # one past the last coordinate in v
    feat: int  # first column of the block in the feature vector phi / in w
    embed: np.ndarray  # (m*m, d_b): vec(M_b) = embed @ v_b (off-diagonals duplicated)
    pick: np.ndarray  # (d_b,): positions in vec(M_b) of the coordinates


def _blocks(model: Model) -> list[_Block]:
    out, lo = [], 0
    feats = (0, model.nx * model.nx, model.nx * model.nx + model.nu * model.nu)
    for m, feat in zip(model.block_sizes, feats, strict=False):
        rows, cols = model.coords(m)
        k = rows.size
        embed = np.zeros((m * m, k))
        embed[rows * m + cols, np.arange(k)] = 1.0
        embed[cols * m + rows, np.arange(k)] = 1.0
        out.append(_Block(m, lo, lo + k, feat, embed, rows * m + cols))
        lo += k
    return out


def _structure(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E, c, e2): w = E v (F x d), c = trace indicator, e2 = diag(E_b'E_b) (1 diag, 2 off)."""
    blocks = _blocks(model)
    d = model.n_coords
    E = np.zeros((model.n_features, d))
    c = np.zeros(d)
    for b in blocks:
        E[b.feat : b.feat + b.m * b.m, b.lo : b.hi] = b.embed
        rows, cols = model.coords(b.m)
        c[b.lo : b.hi] = rows == cols
    e2 = np.where(c > 0, 1.0, 2.0)
    return E, c, e2


def _mats(v: surrogate.Params, blocks: list[_Block]) -> list[surrogate.Params]:
    # numpy's stubs type `ndarray @ jax.Array` as an ndarray; jax's __rmatmul__ makes it a jax.Array
    return [(b.embed @ v[b.lo : b.hi]).reshape(b.m, b.m) for b in blocks]  # type: ignore[misc]


def _spdiff(z, dz):
    """softplus(z + dz) - softplus(z) without cancellation: log1p(sigmoid(z) expm1(dz))."""
    small = jnp.log1p(jax.nn.sigmoid(z) * jnp.expm1(jnp.minimum(dz, 30.0)))
    return jnp.where(dz > 30.0, jax.nn.softplus(z + dz) - jax.nn.softplus(z), small)


def _packing(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, index): the upper triangle of a d x d matrix, packed; index[i, j] in it."""
    rows, cols = np.triu_indices(d)
    index = np.zeros((d, d), dtype=np.int32)
    index[rows, cols] = np.arange(rows.size)
    index[cols, rows] = np.arange(rows.size)
    return rows, cols, index


def _solve(
    A: jax.Array,
    Opk: jax.Array,
    y: jax.Array,
    s: jax.Array,
    rho: jax.Array,
    v0: jax.Array,
    mu_f: jax.Array,
    max_iter: jax.Array,
    model: Model,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Primal-dual path following (NT scaling, Mehrotra) to the central point at mu_f.

    One problem (vmapped by `_fit_batch`). Returns (v, iterations, centred).
    """
    blocks = _blocks(model)
    _, c_np, e2_np = _structure(model)
    c, e2 = jnp.asarray(c_np), jnp.asarray(e2_np)
    d = c_np.size
    nu = float(model.barrier_parameter)
    w = s / jnp.sum(s)
    index = jnp.asarray(_packing(d)[2])

    def loss(v):
        z = A @ v
        return jnp.sum(w * (jax.nn.softplus(z) - y * z)) + rho * (c @ v)

    def sym(x, b):
        return (b.embed @ x[b.lo : b.hi]).reshape(b.m, b.m)

    def coords(M, b):
        rows, cols = model.coords(b.m)
        return M[rows, cols]

    def scaling(v, Sc):
        """Per block (R, Rinv, lam): M = R diag(lam) R', S = Rinv' diag(lam) Rinv (NT)."""
        out = []
        for b in blocks:
            M, S = sym(v, b), sym(Sc, b)
            if model.diagonal:
                m_, s_ = jnp.diag(M), jnp.diag(S)
                r = (m_ / s_) ** 0.25
                out.append((jnp.diag(r), jnp.diag(1.0 / r), jnp.sqrt(m_ * s_)))
            else:
                LM, LS = jnp.linalg.cholesky(M), jnp.linalg.cholesky(S)
                _, sv, Vt = jnp.linalg.svd(LS.T @ LM)
                R = (LM @ Vt.T) * sv**-0.5
                LMinv = jax.scipy.linalg.solve_triangular(LM, jnp.eye(b.m), lower=True)
                Rinv = (sv**0.5)[:, None] * (Vt @ LMinv)
                out.append((R, Rinv, sv))
        return out

    def lam_coords(scal, f):
        """Coordinates of the blocks diag(f(lam))."""
        return jnp.concatenate(
            [coords(jnp.diag(f(lam)), b) for b, (_, _, lam) in zip(blocks, scal, strict=True)]
        )

    def rel_eigs(x, scal):
        """Eigenvalues of Lam^-1/2 X Lam^-1/2 per block (the relative step along x)."""
        out = []
        for b, (_, _, lam) in zip(blocks, scal, strict=True):
            if model.diagonal:
                out.append(x[b.lo : b.hi] / lam)
            else:
                ih = lam**-0.5
                out.append(jnp.linalg.eigvalsh(ih[:, None] * sym(x, b) * ih[None, :]))
        return jnp.concatenate(out)

    def max_step(eig):
        emin = jnp.min(eig)
        return jnp.where(emin < 0.0, -1.0 / emin, jnp.inf)

    def step(state):
        v, Sc, it, polish, done = state
        z = A @ v
        sig = jax.nn.sigmoid(z)
        q = A.T @ (w * (sig - y)) + rho * c  # grad F
        H = ((w * sig * (1.0 - sig)) @ Opk)[index]  # Hess F from the packed row products
        scal = scaling(v, Sc)
        T = jnp.zeros((d, d))  # v = T x: the NT-scaled coordinates x of the blocks
        for b, (R, _, _) in zip(blocks, scal, strict=True):
            T = T.at[b.lo : b.hi, b.lo : b.hi].set(jnp.kron(R, R)[b.pick] @ b.embed)
        HX = T.T @ H @ T + jnp.diag(e2)
        cf = jax.scipy.linalg.cho_factor(0.5 * (HX + HX.T), lower=True)
        lamv = lam_coords(scal, lambda x: x)
        Tq = T.T @ q
        rt = Tq - lamv  # the scaled dual residual T'(grad F - S)
        mu = sum(jnp.sum(lam * lam) for _, _, lam in scal) / nu

        def solve(Zc):
            """(dX, dS) with T'HT dX - e2 dS = -rt and dX + dS = Z (scaled complementarity)."""
            dX = jax.scipy.linalg.cho_solve(cf, -rt + e2 * Zc)
            return dX, Zc - dX

        # predictor: the Newton direction towards mu_f (~ affine scaling until the end)
        dXa, dSa = solve(lam_coords(scal, lambda x: mu_f / x - x))
        ap = jnp.minimum(1.0, max_step(rel_eigs(dXa, scal)))
        ad = jnp.minimum(1.0, max_step(rel_eigs(dSa, scal)))
        mu_aff: jax.Array | float = 0.0
        for b, (_, _, lam) in zip(blocks, scal, strict=True):
            Lm = jnp.diag(lam)
            mu_aff = mu_aff + jnp.sum((Lm + ap * sym(dXa, b)) * (Lm + ad * sym(dSa, b)))
        sigma = jnp.clip((mu_aff / nu / mu) ** 3, 0.0, 1.0)
        floor = jnp.minimum(mu, RESIDUAL_FLOOR * (rt @ rt) / nu)
        mu_t = jnp.maximum(jnp.maximum(sigma * mu, mu_f), floor)
        # corrector: Lam o (dX + dS) = mu_t I - Lam^2 - (dXa dSa + dSa dXa) / 2
        Zc = []
        for b, (_, _, lam) in zip(blocks, scal, strict=True):
            Xa, Sa = sym(dXa, b), sym(dSa, b)
            rhs = mu_t * jnp.eye(b.m) - jnp.diag(lam * lam) - 0.5 * (Xa @ Sa + Sa @ Xa)
            Zc.append(coords(rhs / (0.5 * (lam[:, None] + lam[None, :])), b))
        dX, dS = solve(jnp.concatenate(Zc))
        # merit: phi = F - mu_t log det M; its slope along dX in the scaled coordinates
        gphi = Tq - mu_t * lam_coords(scal, lambda x: 1.0 / x)
        # not a descent direction of phi: the pure centring direction (Newton on the
        # central-path equations at mu_t, -(T'HT + e2)^-1 grad phi: always one)
        bad = gphi @ dX >= 0.0
        dXc, dSc = solve(lam_coords(scal, lambda x: mu_t / x - x))
        dX = jnp.where(bad, dXc, dX)
        dS = jnp.where(bad, dSc, dS)
        slope = gphi @ dX
        ep, ed = rel_eigs(dX, scal), rel_eigs(dS, scal)
        a0 = jnp.minimum(1.0, 0.99 * jnp.minimum(max_step(ep), max_step(ed)))
        dv = T @ dX
        dz = A @ dv

        Lams = [jnp.diag(lam) for _, _, lam in scal]

        def residual2(alpha):
            """|T'(grad F - S)|^2 + |sym(X S) - mu_t I|^2 / mu_t at the trial point (scaled)."""
            sa = jax.nn.sigmoid(z + alpha * dz)
            qa = A.T @ (w * (sa - y)) + rho * c
            Sa = lamv + alpha * dS
            rd = T.T @ qa - Sa
            rc: jax.Array | float = 0.0
            for b, Lm in zip(blocks, Lams, strict=True):
                Xb = Lm + alpha * sym(dX, b)
                Sb = Lm + alpha * sym(dS, b)
                Cb = 0.5 * (Xb @ Sb + Sb @ Xb) - mu_t * jnp.eye(b.m)
                rc = rc + jnp.sum(Cb * Cb)
            return rd @ (rd / e2) + rc / mu_t

        r0 = residual2(0.0)

        def accept(alpha):
            """Armijo on the barrier merit, or a decrease of the KKT residual.

            Either suffices (measured: the merit alone stalls on steps ~1e-3 where the NT
            model underestimates the primal barrier's curvature; the residual alone fails far
            from the solution, where the log-loss is far from its quadratic model).
            """
            data = jnp.sum(w * (_spdiff(z, alpha * dz) - y * alpha * dz)) + rho * alpha * (c @ dv)
            merit = data - mu_t * jnp.sum(jnp.log1p(alpha * ep)) <= 0.01 * alpha * slope
            return merit | (residual2(alpha) <= (1.0 - 0.02 * alpha) * r0)

        def backtrack(c_):
            alpha, _, k = c_
            return 0.5 * alpha, accept(0.5 * alpha), k + 1

        quadratic = slope > -1e-6 * mu_t  # Newton's local regime: the full step
        alpha, ok, _ = jax.lax.while_loop(
            lambda c_: ~c_[1] & (c_[2] < 60), backtrack, (a0, quadratic | accept(a0), 0)
        )
        alpha = jnp.where(ok, alpha, 0.0)
        v_new = v + alpha * dv
        S_new = jnp.concatenate(
            [
                coords(sym(Sc, b) + alpha * (Rinv.T @ sym(dS, b) @ Rinv), b)
                for b, (_, Rinv, _) in zip(blocks, scal, strict=True)
            ]
        )
        finite = jnp.all(jnp.isfinite(v_new)) & jnp.all(jnp.isfinite(S_new))
        v_new = jnp.where(finite, v_new, v)
        S_new = jnp.where(finite, S_new, Sc)
        # at mu_f with a relative step <= 1e-4: two more (quadratically convergent) steps
        delta = jnp.max(jnp.abs(ep)) + jnp.max(jnp.abs(ed))
        polish_new = polish + ((mu_t <= mu_f) & (delta <= 1e-4)).astype(polish.dtype)
        done_new = (polish_new >= 2) | ~ok | ~finite  # centred, or stalled (not converged)
        keep = lambda a, b: jnp.where(done, a, b)  # noqa: E731
        return (
            keep(v, v_new),
            keep(Sc, S_new),
            keep(it, it + 1),
            keep(polish, polish_new),
            done | done_new,
        )

    mu0 = jnp.maximum(loss(v0), 1e-3) / nu
    S0 = jnp.concatenate([coords(mu0 * jnp.linalg.inv(sym(v0, b)), b) for b in blocks])
    state = (v0, S0, jnp.int32(0), jnp.int32(0), jnp.bool_(False))
    state = jax.lax.while_loop(lambda st: ~st[4] & (st[2] < max_iter), step, state)
    v, _, it, polish, _ = state
    return v, it, polish >= 2


def _certify(
    G: jax.Array,
    A: jax.Array,
    y: jax.Array,
    s: jax.Array,
    rho: jax.Array,
    v: jax.Array,
    model: Model,
) -> tuple[jax.Array | float, ...]:
    """(F, gap, stationarity, complementarity, beta) of v (see the module docstring)."""
    blocks = _blocks(model)
    _, c_np, _ = _structure(model)
    c = jnp.asarray(c_np)
    w = s / jnp.sum(s)
    z = A @ v
    sig = jax.nn.sigmoid(z)
    F = jnp.sum(w * (jax.nn.softplus(z) - y * z)) + rho * (c @ v)
    gw = G.T @ (w * (sig - y))
    Ss, Ms = [], []
    for b, M in zip(blocks, _mats(v, blocks), strict=True):
        S = gw[b.feat : b.feat + b.m * b.m].reshape(b.m, b.m)
        S = jnp.diag(jnp.diag(S)) if model.diagonal else 0.5 * (S + S.T)
        Ss.append(S + rho * jnp.eye(b.m))
        Ms.append(M)
    lmin = jnp.min(jnp.stack([jnp.linalg.eigvalsh(S)[0] for S in Ss]))
    scale = jnp.max(jnp.stack([jnp.max(jnp.abs(S)) for S in Ss]))
    lmin_safe = lmin - 1e-14 * scale  # eigvalsh's rounding, so the scaled S is surely PSD
    beta = jnp.where(lmin_safe < 0.0, jnp.minimum(1.0, rho / (rho - lmin_safe)), 1.0)
    comp = sum(jnp.sum(S * M) for S, M in zip(Ss, Ms, strict=True))
    trace = c @ v
    p = beta * sig + (1.0 - beta) * y
    kl = (
        jax.scipy.special.xlogy(p, p)
        + jax.scipy.special.xlogy(1.0 - p, 1.0 - p)
        + p * jax.nn.softplus(-z)
        + (1.0 - p) * jax.nn.softplus(z)
    )
    kl = jnp.where(beta < 1.0, jnp.maximum(kl, 0.0), 0.0)
    gap = jnp.sum(w * kl) + beta * comp + (1.0 - beta) * rho * trace
    return F, jnp.maximum(gap, 0.0), jnp.maximum(-lmin, 0.0), comp, beta


@partial(jax.jit, static_argnames=("model",))
def _fit_batch(
    G: jax.Array,
    y: jax.Array,
    s: jax.Array,
    rho: jax.Array,
    v0: jax.Array,
    mu_f: jax.Array,
    max_iter: jax.Array,
    *,
    model: Model,
) -> tuple[jax.Array, ...]:
    """`_solve` and `_certify` vmapped over (s, rho, v0); G and y shared."""
    _TRACES["fit_batch"] += 1
    E, _, _ = _structure(model)
    A = G @ jnp.asarray(E)
    rows, cols, _ = _packing(A.shape[1])
    Opk = A[:, rows] * A[:, cols]

    def one(s_k, rho_k, v0_k):
        v, it, centred = _solve(A, Opk, y, s_k, rho_k, v0_k, mu_f, max_iter, model)
        return (v, it, centred, *_certify(G, A, y, s_k, rho_k, v, model))

    return jax.vmap(one)(s, rho, v0)


class ConvexFit(NamedTuple):
    """One certified solution of eq:learn:prob (numpy arrays; Q, R, P exactly symmetric).

    ``loss``: F(w). ``gap``: an upper bound on F(w) - F* from a dual feasible point (see the
    module docstring); ``rel_gap`` = gap / max(1, |F|). ``stationarity``: the negative part of
    the smallest eigenvalue of the dual blocks S_b (= blocks of grad F; 0 at a KKT point);
    ``complementarity``: sum_b <S_b, M_b>. ``converged``: centred at mu_f and ``rel_gap`` <=
    `CERTIFIED_REL_GAP`. ``iterations``: interior-point iterations. P = 0 without a terminal
    block (``model.terminal`` False).
    """

    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    w: np.ndarray
    loss: float
    gap: float
    rel_gap: float
    stationarity: float
    complementarity: float
    iterations: int
    converged: bool
    rho: float
    model: Model

    def theta(self, jitter: float = 0.0) -> Theta:
        """The fit as a `Theta`, each matrix plus ``jitter`` I (e.g. to keep R definite)."""
        return Theta(*(M + jitter * np.eye(M.shape[0]) for M in (self.Q, self.R, self.P)))

    def sigma(self, features: npt.ArrayLike) -> np.ndarray:
        """sigma_theta of trajectories given by their `surrogate.features` (eq:quad_cost)."""
        return np.asarray(features, dtype=float) @ self.w


def model_for(
    n_features: int, nu: int | None = None, *, diagonal: bool = False, terminal: bool = True
) -> Model:
    """`Model` from the feature width F = 2 nx^2 + nu^2 (``nu`` if F is ambiguous)."""
    layout = surrogate.PreferenceSurrogate.layout_for(n_features, nu, diagonal)
    return Model(layout.nx, layout.nu, diagonal, terminal)


def _init_coords(init: Init, model: Model) -> np.ndarray:
    """Coordinates v of a strictly feasible start from a Theta / (Q, R, P) (shifted if needed)."""
    mats = [init.Q, init.R, init.P] if isinstance(init, Theta) else list(init)
    v = []
    for m, M in zip(model.block_sizes, mats, strict=False):
        M = np.asarray(M, dtype=float)
        if M.shape != (m, m):
            raise ValueError(f"init block has shape {M.shape}, expected ({m}, {m})")
        M = 0.5 * (M + M.T)
        if model.diagonal:
            M = np.diag(np.diag(M))
        scale = max(float(np.max(np.abs(M))), 1e-12)
        lmin = np.linalg.eigvalsh(M)[0]
        if lmin < 1e-6 * scale:
            M = M + (1e-6 * scale - lmin) * np.eye(m)
        rows, cols = model.coords(m)
        v.append(M[rows, cols])
    return np.concatenate(v)


def _scaled(v: np.ndarray, G: np.ndarray, s: np.ndarray, model: Model) -> np.ndarray:
    """alpha v, alpha > 0 making the weighted RMS of z = G E v one.

    Only the start's scale: Newton steps from |z| >> 1 (the loss' linear regime, curvature ~ 0)
    are unreliable (measured: divergence from starts 1e4 too large); the solution does not
    depend on the start.
    """
    E, _, _ = _structure(model)
    z = G @ (E @ v)
    rms = np.sqrt(np.sum(s * z * z) / np.sum(s))
    return v / rms if np.isfinite(rms) and rms > 1e-300 else v


def _default_start(G: np.ndarray, s: np.ndarray, model: Model) -> np.ndarray:
    """M_b = alpha I, scaled by `_scaled`."""
    _, c, _ = _structure(model)
    return _scaled(c.copy(), G, s, model)


def fit_rows(
    G: npt.ArrayLike,
    labels: npt.ArrayLike,
    weights: npt.ArrayLike,
    rho: npt.ArrayLike,
    model: Model,
    *,
    init: Init | None = None,
    gap_tol: float = GAP_TOL,
    max_iter: int = MAX_ITER,
    capacity_minimum: int = 64,
) -> list[ConvexFit]:
    """`fit_many` on the difference rows G = phi(S) - phi(T) directly, shape (n, F)."""
    G = np.asarray(G, dtype=float)
    y = np.asarray(labels, dtype=float)
    s = np.atleast_2d(np.asarray(weights, dtype=float))
    n = y.shape[0]
    if G.ndim != 2 or G.shape != (n, model.n_features) or n == 0:
        raise ValueError(f"G must have shape (n >= 1, {model.n_features}) matching the labels")
    if not np.all((y >= 0.0) & (y <= 1.0)):
        raise ValueError("labels must lie in [0, 1]")
    if s.ndim != 2 or s.shape[1] != n:
        raise ValueError(f"weights must have shape (K, {n})")
    if not np.all(np.isfinite(s)) or np.any(s < 0.0) or np.any(s.sum(axis=1) <= 0.0):
        raise ValueError("weights must be finite, >= 0, with a positive sum in every problem")
    K = s.shape[0]
    rho_arr = np.broadcast_to(np.asarray(rho, dtype=float), (K,)).copy()
    if not np.all(np.isfinite(rho_arr)) or np.any(rho_arr <= 0.0):
        raise ValueError("rho must be positive and finite (at 0 the optimum may not exist)")
    if not gap_tol > 0.0:
        raise ValueError("gap_tol must be positive")
    cap = capacity(n, capacity_minimum)
    Gp = np.zeros((cap, G.shape[1]))
    Gp[:n] = G
    yp = np.zeros(cap)
    yp[:n] = y
    sp = np.zeros((K, cap))
    sp[:, :n] = s
    if init is None:
        v0 = np.stack([_default_start(Gp, sp[k], model) for k in range(K)])
    else:
        v_init = _init_coords(init, model)
        v0 = np.stack([_scaled(v_init, Gp, sp[k], model) for k in range(K)])
    out = _fit_batch(
        jnp.asarray(Gp), jnp.asarray(yp), jnp.asarray(sp), jnp.asarray(rho_arr),
        jnp.asarray(v0), jnp.float64(gap_tol / model.barrier_parameter), jnp.int32(max_iter),
        model=model,
    )  # fmt: skip
    v, it, centred, F, gap, stat, comp, _ = (np.asarray(a) for a in out)
    blocks = _blocks(model)
    fits = []
    for k in range(K):
        mats = [0.5 * (M + M.T) for M in _mats(v[k], blocks)]
        if not model.terminal:
            mats.append(np.zeros((model.nx, model.nx)))
        Fk, gk = float(F[k]), float(gap[k])
        rel = gk / max(1.0, abs(Fk))
        fit_k = ConvexFit(
            Q=mats[0], R=mats[1], P=mats[2], w=np.concatenate([M.ravel() for M in mats]),
            loss=Fk, gap=gk, rel_gap=rel, stationarity=float(stat[k]),
            complementarity=float(comp[k]), iterations=int(it[k]),
            converged=bool(centred[k]) and rel <= CERTIFIED_REL_GAP,
            rho=float(rho_arr[k]), model=model,
        )  # fmt: skip
        fits.append(fit_k)
    return fits


def fit_many(
    features_T: npt.ArrayLike,
    features_S: npt.ArrayLike,
    labels: npt.ArrayLike,
    weights: npt.ArrayLike,
    rho: npt.ArrayLike,
    *,
    diagonal: bool = False,
    terminal: bool = True,
    nu: int | None = None,
    init: Init | None = None,
    gap_tol: float = GAP_TOL,
    max_iter: int = MAX_ITER,
    capacity_minimum: int = 64,
) -> list[ConvexFit]:
    """Solve K instances of eq:learn:prob on the same rows in one vmapped call.

    Why batched: K-fold cross-validation over a rho grid and bootstrap ensembles are K problems
    on the same rows; one call costs about as much as its slowest member.

    Args:
        features_T, features_S: (n, F) `surrogate.features` of the first and second trajectories.
        labels: (n,) y_l in [0, 1]; 1 means T_l preferred, 0.5 a tie (soft label).
        weights: (K, n) sample weights s >= 0 per problem (0 = row left out, e.g. a CV test
            fold; integer counts = a bootstrap resample); (n,) for K = 1.
        rho: scalar or (K,) regularization weights > 0 of rho (tr Q + tr R + tr P), which is
            the paper's rho ||L||^2 on the factors (paper: 1e-4).
        diagonal: diagonal Q, R, P only. terminal: False fixes P = 0 (drops the x_N term).
        nu: number of inputs, only if F = 2 nx^2 + nu^2 is ambiguous.
        init: optional start (`Theta` or (Q, R, P)); the result does not depend on it.
        gap_tol: duality gap of the returned central-path point (each fit reports its own
            certified bound).
        max_iter: iterations at most per problem.
        capacity_minimum: smallest padded row count (`surrogate.capacity`).

    Returns:
        K `ConvexFit`, in the order of the rows of ``weights``.
    """
    fT = np.asarray(features_T, dtype=float)
    fS = np.asarray(features_S, dtype=float)
    if fT.ndim != 2 or fT.shape != fS.shape:
        raise ValueError("features_T and features_S must be (n, F) arrays of the same shape")
    model = model_for(fT.shape[1], nu, diagonal=diagonal, terminal=terminal)
    return fit_rows(
        fS - fT, labels, weights, rho, model, init=init, gap_tol=gap_tol, max_iter=max_iter,
        capacity_minimum=capacity_minimum,
    )  # fmt: skip


def fit(
    features_T: npt.ArrayLike,
    features_S: npt.ArrayLike,
    labels: npt.ArrayLike,
    *,
    rho: float = 1e-4,
    weights: npt.ArrayLike | None = None,
    diagonal: bool = False,
    terminal: bool = True,
    nu: int | None = None,
    init: Init | None = None,
    gap_tol: float = GAP_TOL,
    max_iter: int = MAX_ITER,
) -> ConvexFit:
    """Solve eq:learn:prob once (see `fit_many`); ``weights`` (n,), default all ones."""
    n = np.asarray(labels).shape[0]
    s = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    return fit_many(
        features_T, features_S, labels, s[None, :], rho, diagonal=diagonal, terminal=terminal,
        nu=nu, init=init, gap_tol=gap_tol, max_iter=max_iter,
    )[0]  # fmt: skip


def log_likelihood(
    result: ConvexFit,
    features_T: npt.ArrayLike,
    features_S: npt.ArrayLike,
    labels: npt.ArrayLike,
    weights: npt.ArrayLike | None = None,
    *,
    mean: bool = True,
) -> float:
    """Log-likelihood of labelled pairs under a fit: sum_l s_l (y log p + (1 - y) log(1 - p)).

    p = P(T_l preferred) = sigmoid(sigma(S_l) - sigma(T_l)) (eq:prob). The weighted mean
    (``mean=True``; -loss without the regularizer) or the weighted sum. For cross-validation
    pass a fold's held-out rows, or all rows with the held-out 0/1 mask as ``weights``.
    """
    fT = np.asarray(features_T, dtype=float)
    z = np.asarray(features_S, dtype=float) @ result.w - fT @ result.w
    y = np.asarray(labels, dtype=float)
    s = np.ones_like(y) if weights is None else np.asarray(weights, dtype=float)
    total = float(-np.sum(s * (np.logaddexp(0.0, z) - y * z)))
    return total / float(np.sum(s)) if mean else total
