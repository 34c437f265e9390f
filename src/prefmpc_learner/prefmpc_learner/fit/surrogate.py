"""Preference surrogate sigma_theta (eq:quad_cost) trained by logistic regression (eq:learn:prob).

sigma_theta(T) = sum_{i<N} (x_i' Q x_i + u_i' R u_i) + x_N' P x_N is linear in (Q, R, P):
sigma_theta(T) = phi(T) . w(theta) with the per-trajectory statistics
phi(T) = (vec sum_{i<N} x_i x_i', vec sum_{i<N} u_i u_i', vec x_N x_N')  (see `features`) and
w = (vec Q, vec R, vec P). The sigma of every trajectory is one matrix product.

Parameterization (theta = the factors): Q = L_Q L_Q', R = L_R L_R', P = L_P L_P' with L lower
triangular; the parameter vector stacks the lower-triangle entries (row-major, numpy
``tril_indices`` order) of L_Q, L_R, L_P. Diagonal variant: Q = diag(q^2), R = diag(r^2),
P = diag(p^2), parameters (q, r, p). Regularization r(theta) = reg ||params||^2.

Loss: with z = sigma(S) - sigma(T), P(T, S) = sigmoid(z) (eq:prob) and
L(p, P) = -p log_sigmoid(z) - (1 - p) log_sigmoid(-z); p = 1 means T (first) preferred, p in
(0, 1) (e.g. 0.5 for a tie) is a soft label.

Training: ``adam_steps`` Adam steps inside one jitted ``lax.scan``, then scipy L-BFGS-B
(``jac=True``) on a jitted value_and_grad from Adam's point. This module enables JAX float64
(``jax_enable_x64``), single-threaded XLA CPU kernels (`XLA_CPU_FLAG`) and the persistent
compilation cache (`compilation_cache_dir`) at import. Datasets
are padded with zero rows and a mask to a capacity bucket (next power of two >= n, at least 64)
so that changing n within a bucket reuses the compiled code (see `trace_counts`).

Random initialization (``init=None``): full: L = diag(exp(0.5 g)) + 0.1 * (strictly lower g),
diagonal: q = exp(0.5 g), g standard normal, times ``init_scale``; drawn from ``key`` (numpy
Generator, int seed or JAX PRNG key).
"""

from __future__ import annotations

import collections
import os
from collections.abc import Sequence
from functools import partial
from types import ModuleType
from typing import NamedTuple, TypeVar

XLA_CPU_FLAG = "--xla_cpu_multi_thread_eigen"
"""Single-threaded XLA CPU kernels (set at import unless XLA_FLAGS already names the flag):
multi-threaded Eigen splits reductions by thread count, so the fitted theta would change in its
last bits with the number of cores or processes; single-threaded, a seed gives the same theta
everywhere. Takes effect only if no JAX computation ran in the process before this import."""
if XLA_CPU_FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {XLA_CPU_FLAG}=false".strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

COMPILATION_CACHE_MIN_SECONDS = 0.1
"""Compilations at least this long are kept in JAX's persistent compilation cache."""


def compilation_cache_dir() -> str:
    """JAX's persistent compilation cache: ``$JAX_COMPILATION_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/prefmpc/jax`` (``~/.cache/prefmpc/jax``).

    Why: every process compiles the training functions anew (one per capacity bucket, 0.3-2 s
    each, 5-9 s of a seed's 10-20 s; each experiment worker again); from the cache a process
    loads the same executables instead. ``JAX_ENABLE_COMPILATION_CACHE=false`` turns it off.
    """
    explicit = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if explicit:
        return explicit
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "prefmpc", "jax")


jax.config.update("jax_compilation_cache_dir", compilation_cache_dir())
if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
    jax.config.update("jax_persistent_cache_min_compile_time_secs", COMPILATION_CACHE_MIN_SECONDS)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from scipy.optimize import minimize  # noqa: E402
from scipy.special import expit  # noqa: E402

from prefmpc_learner.blas import one_blas_thread  # noqa: E402
from prefmpc_learner.trajectory import Trajectory  # noqa: E402
from prefmpc_mpc.theta import Theta  # noqa: E402

# numpy in, numpy out; jnp in, jnp out
Params = TypeVar("Params", np.ndarray, jax.Array)


__all__ = [
    "Layout",
    "PreferenceSurrogate",
    "capacity",
    "features",
    "objective",
    "params_to_theta",
    "params_to_weights",
    "random_params",
    "theta_to_params",
    "theta_to_weights",
    "trace_counts",
]

_TRACES: collections.Counter = collections.Counter()


def trace_counts() -> dict[str, int]:
    """How many times each jitted training function was traced (= compiled), by name."""
    return dict(_TRACES)


class Layout(NamedTuple):
    """Static description of the parameter vector (hashable: a jit static argument)."""

    nx: int
    nu: int
    diagonal: bool = False

    def sizes(self) -> tuple[int, int, int]:
        """Number of parameters of the Q, R and P blocks."""
        if self.diagonal:
            return self.nx, self.nu, self.nx
        t = lambda n: n * (n + 1) // 2  # noqa: E731
        return t(self.nx), t(self.nu), t(self.nx)

    @property
    def n_params(self) -> int:
        return sum(self.sizes())

    @property
    def n_features(self) -> int:
        return 2 * self.nx * self.nx + self.nu * self.nu


def features(trajs: Trajectory | Sequence[Trajectory]) -> np.ndarray:
    """phi(T) = (vec sum_{i<N} x_i x_i', vec sum_{i<N} u_i u_i', vec x_N x_N'), shape (n, F).

    F = 2 nx^2 + nu^2; sigma_theta(T) = phi(T) . (vec Q, vec R, vec P) (eq:quad_cost).
    A single trajectory gives shape (F,).
    """
    if isinstance(trajs, Trajectory):
        return features([trajs])[0]
    x = np.stack([t.x for t in trajs])
    u = np.stack([t.u for t in trajs])
    n = x.shape[0]
    sxx = np.einsum("nti,ntj->nij", x[:, :-1], x[:, :-1]).reshape(n, -1)
    suu = np.einsum("nti,ntj->nij", u, u).reshape(n, -1)
    sxn = np.einsum("ni,nj->nij", x[:, -1], x[:, -1]).reshape(n, -1)
    return np.concatenate([sxx, suu, sxn], axis=1)


def _embedding(n: int, diagonal: bool) -> np.ndarray:
    """Constant 0/1 matrix E with vec(L) = E b (row-major vec; b = tril entries or diagonal)."""
    rows, cols = (np.arange(n), np.arange(n)) if diagonal else np.tril_indices(n)
    E = np.zeros((n * n, rows.size))
    E[rows * n + cols, np.arange(rows.size)] = 1.0
    return E


def _matrices(params: Params, layout: Layout, xp: ModuleType) -> list[Params]:
    """(Q, R, P) from the parameter vector; only matmuls and reshapes (cheap to compile)."""
    nq, nr, _ = layout.sizes()
    blocks = params[:nq], params[nq : nq + nr], params[nq + nr :]
    out = []
    for b, n in zip(blocks, (layout.nx, layout.nu, layout.nx), strict=True):
        E = _embedding(n, layout.diagonal)
        if layout.diagonal:
            out.append((E @ (b * b)).reshape(n, n))
        else:
            L = (E @ b).reshape(n, n)
            out.append(L @ L.T)
    # numpy's stubs type `ndarray @ jax.Array` as an ndarray; jax's __rmatmul__ makes it a jax.Array
    return out  # type: ignore[return-value]


def params_to_weights(params: Params, layout: Layout) -> Params:
    """w = (vec Q, vec R, vec P) from the parameters (jnp in, jnp out; numpy in, numpy out)."""
    xp = jnp if isinstance(params, jax.Array) else np
    return xp.concatenate([M.reshape(-1) for M in _matrices(params, layout, xp)])


def theta_to_weights(theta: Theta) -> np.ndarray:
    """w = (vec Q, vec R, vec P) of a Theta."""
    return np.concatenate([np.asarray(M, dtype=float).ravel() for M in (theta.Q, theta.R, theta.P)])


def params_to_theta(params: npt.ArrayLike, layout: Layout, jitter: float = 0.0) -> Theta:
    """Theta(Q, R, P) of the parameters, each plus ``jitter`` * I (symmetrized)."""
    mats = _matrices(np.asarray(params, dtype=float), layout, np)
    Q, R, P = (0.5 * (M + M.T) + jitter * np.eye(M.shape[0]) for M in mats)
    return Theta(Q=Q, R=R, P=P)


def _factor(M: np.ndarray) -> np.ndarray:
    """Lower-triangular L with L L' = M for a symmetric PSD M (eigenvalue clip + QR if needed)."""
    M = 0.5 * (M + M.T)
    try:
        return np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh(M)
        S = vecs * np.sqrt(np.clip(vals, 0.0, None))  # S S' = M
        _, r = np.linalg.qr(S.T)  # S' = q r  ->  M = r' r
        return r.T


def theta_to_params(theta: Theta, layout: Layout) -> np.ndarray:
    """Parameters representing ``theta`` (Cholesky factors; sqrt of diagonals if diagonal)."""
    mats = [np.asarray(M, dtype=float) for M in (theta.Q, theta.R, theta.P)]
    if layout.diagonal:
        return np.concatenate([np.sqrt(np.clip(np.diag(M), 0.0, None)) for M in mats])
    parts = []
    for M in mats:
        rows, cols = np.tril_indices(M.shape[0])
        parts.append(_factor(M)[rows, cols])
    return np.concatenate(parts)


def random_params(
    layout: Layout, key: jax.Array | int | None = None, scale: float = 1.0
) -> np.ndarray:
    """Random parameters (see the module docstring for the distribution)."""
    n = layout.n_params
    if isinstance(key, jax.Array):
        g = np.asarray(jax.random.normal(key, (n,), dtype=jnp.float64))
    else:
        g = np.random.default_rng(key).standard_normal(n)
    if layout.diagonal:
        return scale * np.exp(0.5 * g)
    out = np.empty(n)
    start = 0
    for m in (layout.nx, layout.nu, layout.nx):
        rows, cols = np.tril_indices(m)
        k = rows.size
        gb = g[start : start + k]
        out[start : start + k] = scale * np.where(rows == cols, np.exp(0.5 * gb), 0.1 * gb)
        start += k
    return out


def objective(
    params: jax.Array, G: jax.Array, y: jax.Array, mask: jax.Array, reg: jax.Array, layout: Layout
) -> jax.Array:
    """reg ||params||^2 + mean_l L(p_l, P(T_l, S_l)) (eq:learn:prob), masked rows ignored.

    ``G`` holds phi(S_l) - phi(T_l) per row, so z = G w = sigma(S) - sigma(T).
    """
    z = G @ params_to_weights(params, layout)
    ce = -(y * jax.nn.log_sigmoid(z) + (1.0 - y) * jax.nn.log_sigmoid(-z))
    return reg * jnp.sum(params * params) + jnp.sum(mask * ce) / jnp.maximum(jnp.sum(mask), 1.0)


@partial(jax.jit, static_argnames=("layout", "steps"))
def _adam(
    params: jax.Array,
    G: jax.Array,
    y: jax.Array,
    mask: jax.Array,
    reg: jax.Array,
    lr: jax.Array,
    b1: jax.Array,
    b2: jax.Array,
    eps: jax.Array,
    *,
    layout: Layout,
    steps: int,
) -> tuple[jax.Array, jax.Array]:
    _TRACES["adam"] += 1
    grad = jax.grad(objective)

    def step(carry, t):
        p, m, v = carry
        g = grad(p, G, y, mask, reg, layout)
        m = b1 * m + (1.0 - b1) * g
        v = b2 * v + (1.0 - b2) * g * g
        p = p - lr * (m / (1.0 - b1**t)) / (jnp.sqrt(v / (1.0 - b2**t)) + eps)
        return (p, m, v), None

    zeros = jnp.zeros_like(params)
    ts = jnp.arange(1, steps + 1, dtype=params.dtype)
    (p, _, _), _ = jax.lax.scan(step, (params, zeros, zeros), ts)
    return p, objective(p, G, y, mask, reg, layout)


@partial(jax.jit, static_argnames=("layout",))
def _value_and_grad(
    params: jax.Array,
    G: jax.Array,
    y: jax.Array,
    mask: jax.Array,
    reg: jax.Array,
    *,
    layout: Layout,
) -> tuple[jax.Array, jax.Array]:
    _TRACES["value_and_grad"] += 1
    return jax.value_and_grad(objective)(params, G, y, mask, reg, layout)


def capacity(n: int, minimum: int = 64) -> int:
    """Padded dataset size: the next power of two >= n, at least ``minimum``."""
    return max(minimum, 1 << max(n - 1, 0).bit_length())


class PreferenceSurrogate:
    """Quadratic MPC objective learned from pairwise preferences (scikit-learn-like).

    Args:
        diagonal: learn diagonal Q, R, P (parameters q, r, p with Q = diag(q^2)).
        reg: rho of r(theta) = rho ||theta||^2 over the factors (paper: 1e-4).
        adam_steps, lr, b1, b2, adam_eps: Adam settings (paper: 1000, 1e-3, 0.9, 0.999).
        lbfgs_maxiter, lbfgs_gtol: L-BFGS-B refinement limits (0 iterations skip it); the
            defaults mirror jaxopt.LBFGSB's (maxiter 500, tol 1e-3), the paper's solver; scipy's
            gtol bounds the projected gradient's max-abs entry.
        init_scale: scale of the random initialization.
        jitter: added to the diagonal of Q, R, P in ``theta_`` (keeps R strictly positive
            definite for the MPC if a factor collapses; the loss uses the exact factors).

    Fitted attributes: ``params_`` (parameter vector), ``theta_`` (`Theta`), ``loss_`` (final
    objective), ``adam_loss_``, ``n_iter_`` (L-BFGS-B iterations), ``layout_``.
    """

    def __init__(
        self,
        diagonal: bool = False,
        reg: float = 1e-4,
        adam_steps: int = 1000,
        lr: float = 1e-3,
        b1: float = 0.9,
        b2: float = 0.999,
        adam_eps: float = 1e-8,
        lbfgs_maxiter: int = 500,
        lbfgs_gtol: float = 1e-3,
        init_scale: float = 1.0,
        jitter: float = 1e-9,
    ) -> None:
        self.diagonal = diagonal
        self.reg = reg
        self.adam_steps = adam_steps
        self.lr = lr
        self.b1 = b1
        self.b2 = b2
        self.adam_eps = adam_eps
        self.lbfgs_maxiter = lbfgs_maxiter
        self.lbfgs_gtol = lbfgs_gtol
        self.init_scale = init_scale
        self.jitter = jitter

    @staticmethod
    def layout_for(n_features: int, nu: int | None = None, diagonal: bool = False) -> Layout:
        """Layout from the feature width F = 2 nx^2 + nu^2 (and nu if F is ambiguous)."""
        sols = [
            (nx, m)
            for m in ([nu] if nu is not None else range(1, int(np.sqrt(n_features)) + 1))
            for nx in range(1, int(np.sqrt(n_features / 2)) + 1)
            if 2 * nx * nx + m * m == n_features
        ]
        if len(sols) != 1:
            raise ValueError(f"cannot infer (nx, nu) from feature width {n_features}; pass nu")
        return Layout(*sols[0], diagonal)

    def fit(self, features_T, features_S, labels, *, init=None, key=None, nu=None):
        """Solve eq:learn:prob for pairs (T_l, S_l, p_l) given by their `features`.

        Args:
            features_T, features_S: (n, F) statistics of the first and second trajectories.
            labels: (n,) p_l in [0, 1]; 1 means T_l preferred (0.5: tie, a soft label).
            init: None (random, needs ``key``), a `Theta`, or a parameter vector.
            key: numpy Generator, int seed or JAX key for the random initialization.
            nu: number of inputs; only needed if F = 2 nx^2 + nu^2 is ambiguous.
        """
        fT = np.asarray(features_T, dtype=float)
        fS = np.asarray(features_S, dtype=float)
        y = np.asarray(labels, dtype=float)
        n = y.shape[0]
        if fT.shape != fS.shape or fT.shape[0] != n or n == 0:
            raise ValueError("features_T, features_S and labels must have n >= 1 matching rows")
        layout = self.layout_for(fT.shape[1], nu, self.diagonal)
        if init is None:
            if key is None:
                raise ValueError("random initialization needs an explicit key")
            p0 = random_params(layout, key, self.init_scale)
        elif isinstance(init, Theta):
            p0 = theta_to_params(init, layout)
        else:
            p0 = np.array(init, dtype=float)
            if p0.shape != (layout.n_params,):
                raise ValueError(f"init must have shape ({layout.n_params},)")

        cap = capacity(n)
        G_pad = np.zeros((cap, fT.shape[1]))
        G_pad[:n] = fS - fT
        y_pad = np.zeros(cap)
        y_pad[:n] = y
        mask_pad = np.zeros(cap)
        mask_pad[:n] = 1.0
        G, yp, mask = jnp.asarray(G_pad), jnp.asarray(y_pad), jnp.asarray(mask_pad)
        reg = jnp.float64(self.reg)

        params = jnp.asarray(p0)
        adam_loss = float(_value_and_grad(params, G, yp, mask, reg, layout=layout)[0])
        if self.adam_steps > 0:
            params, loss = _adam(
                params, G, yp, mask, reg, jnp.float64(self.lr), jnp.float64(self.b1),
                jnp.float64(self.b2), jnp.float64(self.adam_eps),
                layout=layout, steps=int(self.adam_steps),
            )  # fmt: skip
            adam_loss = float(loss)
        best = np.asarray(params, dtype=float)
        best_loss = adam_loss
        self.n_iter_ = 0
        if self.lbfgs_maxiter > 0:

            def fun(p):
                v, g = _value_and_grad(p, G, yp, mask, reg, layout=layout)
                return float(v), np.asarray(g, dtype=float)

            with one_blas_thread():
                res = minimize(
                    fun, best, jac=True, method="L-BFGS-B",
                    options={"maxiter": int(self.lbfgs_maxiter), "gtol": self.lbfgs_gtol},
                )  # fmt: skip
            self.n_iter_ = int(res.nit)
            if np.isfinite(res.fun) and res.fun <= best_loss:
                best, best_loss = np.asarray(res.x, dtype=float), float(res.fun)

        self.layout_ = layout
        self.params_ = best
        self.loss_ = best_loss
        self.adam_loss_ = adam_loss
        self.weights_ = params_to_weights(best, layout)
        self.theta_ = params_to_theta(best, layout, self.jitter)
        return self

    def sigma(self, features: npt.ArrayLike) -> np.ndarray:
        """sigma_theta of trajectories given by their `features` (eq:quad_cost)."""
        return np.asarray(features, dtype=float) @ self.weights_

    def prob(self, features_T: npt.ArrayLike, features_S: npt.ArrayLike) -> np.ndarray:
        """P_pi(T, S) = 1 / (1 + exp(sigma(T) - sigma(S))) (eq:prob)."""
        z = self.sigma(features_S) - self.sigma(features_T)
        return expit(z)

    def predict(self, features_T: npt.ArrayLike, features_S: npt.ArrayLike) -> np.ndarray:
        """pi_theta(T, S) = 1 if sigma(T) <= sigma(S) else 0 (eq:surrogate)."""
        return (self.sigma(features_T) <= self.sigma(features_S)).astype(int)
