"""Batched closed loop of the condensed box-QP MPC: many initial states, one theta, exact solves.

Why: the learner simulates hundreds to thousands of closed loops per theta (pools, evaluation and
test states), and the per-step path (:class:`prefmpc_mpc.mpc.MPC`: OSQP, then the exact
active-set polish) costs 60-150 us of Python and OSQP per tick. Without state bounds the MPC's
QP is min 0.5 U'PU + (F2 x)'U on the input box, and its exact minimiser is, for a given active
set (which inputs sit on which bound), an affine function of x. So all members advance together:

* per theta, :class:`BatchMPC` builds P = 2H and F2 with `prefmpc_mpc.qp.condensed_qp`, as
  the per-step MPC does (bit-identical QP data);
* every active set met gets one dense solve with P restricted to its free inputs (bit for bit
  the solve of ``BoxQP._region``; new sets of a tick are solved together) and its affine law is
  cached by region id, with the id of its set shifted by one stage (the next tick's guess);
* a tick gathers each member's law, evaluates it (one stacked matmul over members) and checks
  KKT exactly, vectorized: free inputs inside the box, bounded ones with multipliers of the right
  sign. A member whose guess fails does primal-dual active-set iterations (Hintermueller, Ito,
  Kunisch 2002: the rule of `prefmpc_mpc.active_set`) together with the other failing members, up to
  ``max_iter`` law evaluations;
* then, rescue stages: the sets certified at this tick by its nearest members (evaluations
  only, then PDAS from the nearest's), and batched ADMM on the Jacobi-scaled QP (every member
  shares P: one matmul per iteration for all of them), warm started from the member's previous
  exact plan shifted, with PDAS from its iterates, as the MPC polishes OSQP's;
* a member none of these certifies (or that meets a singular reduced solve) is re-simulated
  over its whole trajectory by the per-step path (MPC + the loop of
  ``prefmpc_learner.trajectory.simulate``) and flagged ``fallback``.

Python loops run over ticks and active-set iterations (and over the new active sets' right-hand
sides), never over members. Each member's law and plant step are evaluated by its own small
matmul, so a member's trajectory does not depend on which other members share the batch (up to
which exact solution is found when the active set is degenerate: the same to round-off).

A nonlinear plant (`prefmpc_plant.nonlinear.NonlinearPlant`, e.g. MuJoCo's) is controlled the
same way, by the MPC of its linear model; only the step differs: each tick, every member's next
state comes from the plant's batched step (`step_batch`: one `mujoco.rollout` call for all),
equal to its step one by one, so the batch equals the per-step loop here too.

Cost: a tick of a member whose shifted set certifies is a gather of its law ((nx+1) x (n+nu)
doubles, 3.5 KB here) and ~2 (nx+1)(n+nu) flops; the gather is what it waits on. Thetas whose
active sets rarely repeat (bang-bang plans: a low-rank Q with R -> 0) spend their time in new
reduced solves instead, ~50 us each.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from prefmpc_mpc.mpc import DEFAULT_HORIZON, MPC
from prefmpc_mpc.qp import condensed_qp, prediction_matrices, shift_index
from prefmpc_mpc.theta import Theta
from prefmpc_plant.nonlinear import NonlinearPlant

__all__ = ["BatchMPC", "BatchRollout"]

BATCH_ACTIVE_SET_MAX_ITER = 8
"""Law evaluations per member and tick from its guess (the shifted set, or all inputs free on
the first tick) before the ADMM rescue; the MPC's ACTIVE_SET_MAX_ITER from OSQP's iterate."""
MAX_BATCH_REGIONS = 8192
"""Cached active sets per theta (~3.6 KB each for the default plant); beyond, the cache starts
afresh between two ticks (results do not depend on the cache: a law is a function of its set)."""

ADMM_RHOS = (1e-1, 1e-2, 1e-3)
"""Step sizes of the rescue's ADMM runs on the Jacobi-scaled QP (run side by side: members that
one misses, another certifies; measured on learned thetas with R = 1e-9 I)."""
ADMM_STAGGER = 4
"""Chunks after which each further rho's run joins (the first rho alone certifies most)."""
ADMM_SIGMA = 1e-6
ADMM_CHUNK = 25
ADMM_MAX_ITER = 1000
"""ADMM iterations per run before a member falls back (twice the MPC's OSQP budget per tick)."""
RESCUE_TRIES = 2
"""PDAS starts from ADMM iterates per rho and member before the member falls back."""
RESCUE_PDAS_ITER = 8
"""Law evaluations tried from an ADMM iterate (the MPC's ACTIVE_SET_MAX_ITER)."""

NEIGHBOURS = 4
"""Sets of the nearest members certified at the same tick tried by a member whose own guess
failed (mostly the first tick, which starts cold), before the ADMM rescue."""
MAX_DONORS = 1024
"""Certified members searched for those neighbours (an even subset beyond)."""

_PARKED = 0  # region id of the zero law: members that fell back idle on it at x = 0
_ALL_FREE = 1  # region id of the unconstrained law: the cold-start guess


@dataclass(frozen=True, eq=False)
class BatchRollout:
    """Closed loops of one theta from B initial states.

    Attributes:
        x: states (B, n_steps + 1, nx); ``x[:, 0]`` are the initial states.
        u: applied inputs (B, n_steps, nu), clipped into the box as ``MPC`` clips them.
        certified: (B,) every tick of the member was solved by the batch and certified exactly.
        fallback: (B,) the member was re-simulated by the per-step MPC (then not certified here).
        fallback_step: (B,) the tick at which the batch gave the member up, -1 if it did not.
        iterations: (B, n_steps) law evaluations per member and tick (1 = the guess was the
            solution; 0 after a member was given up).
        new_regions: active sets solved for (cache misses) during this rollout.
        rescued: member-ticks certified only by a rescue stage (the neighbours' sets or ADMM).
        admm_iterations: ADMM iterations of the rescue, summed over members and rhos.
    """

    x: np.ndarray
    u: np.ndarray
    certified: np.ndarray
    fallback: np.ndarray
    fallback_step: np.ndarray
    iterations: np.ndarray
    new_regions: int
    rescued: int = 0
    admm_iterations: int = 0

    @property
    def n_fallback(self) -> int:
        """Members re-simulated by the per-step MPC."""
        return int(self.fallback.sum())

    @property
    def active_set_iterations(self) -> dict[str, float]:
        """Statistics of the law evaluations per tick of the members the batch solved: mean,
        max, total, and the fraction of ticks whose first guess certified."""
        it = self.iterations[~self.fallback]
        if it.size == 0:
            return {"mean": 0.0, "max": 0.0, "total": 0.0, "first_guess": 0.0}
        return {
            "mean": float(it.mean()),
            "max": float(it.max()),
            "total": float(it.sum()),
            "first_guess": float(np.mean(it == 1)),
        }


class BatchMPC:
    """The MPC law of :class:`prefmpc_mpc.mpc.MPC` (condensed, input box only) for a batch of
    closed loops of one theta, each tick solved exactly.

    Build once per theta (the cache of active sets lives here), then :meth:`rollout`.

    Args:
        plant: a :class:`prefmpc_plant.LinearPlant` without state bounds on x_1..x_{N-1}
            (then the MPC's QP is a box QP in U), or a nonlinear plant whose linear model has
            none (stepped by its ``step_batch``).
        theta: the objective; validated against (nx, nu).
        horizon: N.
        max_iter: law evaluations per member and tick before the member falls back.
        max_regions: active sets cached before the cache starts afresh.
        rescue: try the rescue stages (the sets of the nearest certified members, then batched
            ADMM) before a member falls back (False: fall back as soon as PDAS from the guess
            fails).

    Raises:
        ValueError: the plant has state bounds, or the unconstrained law is singular.
    """

    def __init__(
        self,
        plant: Any,
        theta: Theta,
        horizon: int = DEFAULT_HORIZON,
        *,
        max_iter: int = BATCH_ACTIVE_SET_MAX_ITER,
        max_regions: int = MAX_BATCH_REGIONS,
        rescue: bool = True,
    ) -> None:
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon}")
        if max_iter < 1:
            raise ValueError(f"max_iter must be >= 1, got {max_iter}")
        self.plant = plant
        self.horizon = N = int(horizon)
        self.nx, self.nu = nx, nu = plant.B.shape
        self.theta = theta.validate(nx, nu)
        self.max_iter = int(max_iter)
        self.max_regions = max(int(max_regions), 2)
        self.rescue = bool(rescue)
        self._admm: tuple[np.ndarray, list[np.ndarray]] | None = None
        x_lo = np.asarray(plant.x_min, dtype=np.float64)
        x_hi = np.asarray(plant.x_max, dtype=np.float64)
        if N > 1 and np.any(np.isfinite(x_lo) | np.isfinite(x_hi)):
            raise ValueError("BatchMPC solves box QPs: the plant must have no state bounds")
        self._A = np.asarray(plant.A, dtype=np.float64)
        self._B = np.asarray(plant.B, dtype=np.float64)
        self._AT = np.ascontiguousarray(self._A.T)
        self._BT = np.ascontiguousarray(self._B.T)
        self._step_batch = plant.step_batch if isinstance(plant, NonlinearPlant) else None
        self.n = n = N * nu
        Phi, Gamma = prediction_matrices(self._A, self._B, N)
        self._Pd, self._F2 = condensed_qp(Phi, Gamma, theta, N)
        self._u_lo = np.tile(np.asarray(plant.u_min, dtype=np.float64), N)
        self._u_hi = np.tile(np.asarray(plant.u_max, dtype=np.float64), N)
        self._u0_lo = self._u_lo[:nu].copy()
        self._u0_hi = self._u_hi[:nu].copy()
        c = np.diag(self._Pd).copy()
        self._c = c
        self._c_hi = c * self._u_hi  # the PDAS rule exactly as MPC._side computes it
        self._c_lo = c * self._u_lo
        self._mid = 0.5 * (self._u_hi + self._u_lo)
        self._rad = 0.5 * (self._u_hi - self._u_lo)
        self._shift = shift_index([(0, nu, N)], n)
        self._mpc: MPC | None = None
        self._solved = 0  # reduced solves done (cache misses), for the statistics
        self._clear()
        if self.n_regions < 2:
            raise ValueError("the unconstrained law is singular (H not positive definite)")

    # ------------------------------------------------------------------ regions
    def _clear(self) -> None:
        """Empty the cache: the parked zero law and the unconstrained law (ids 0 and 1)."""
        cap = 256
        n, nx, nu = self.n, self.nx, self.nu
        # law[r] (nx+1, n+nu): x1 @ law[r] = (w, u_0) with w_i = U_i - mid_i on a free input,
        # w_i = s_i y_i on one fixed at the bound s_i (+1 upper, -1 lower); u_0 = first input.
        self._law = np.zeros((cap, nx + 1, n + nu))
        self._fixed = np.zeros((cap, n), dtype=bool)
        self._side = np.zeros((cap, n), dtype=np.int8)
        self._next = np.full(cap, -1, dtype=np.int64)  # region id of the shifted set, -1 unknown
        self._index: dict[bytes, int] = {}
        self._count = 1  # id 0: zero law, every input "free", never looked up
        self._next[_PARKED] = _PARKED
        self._lookup(np.zeros((1, n), dtype=np.int8))  # id 1, unless singular

    @property
    def n_regions(self) -> int:
        """Active sets in the cache (with the parked zero law)."""
        return self._count

    def _grow(self) -> None:
        cap = 2 * self._law.shape[0]
        for name, fill in (("_law", 0.0), ("_fixed", False), ("_side", 0), ("_next", -1)):
            old = getattr(self, name)
            new = np.full((cap, *old.shape[1:]), fill, dtype=old.dtype)
            new[: old.shape[0]] = old
            setattr(self, name, new)

    def _solve(self, sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Affine laws of g new active sets ``sides`` (g, n) int8: (Gh, ok) with U = Gh (x, 1),
        Gh (g, n, nx+1), and ok (g,) False where the reduced solve is singular.

        The reduced system of each set is the one ``MPC._region`` solves, bit for bit: P
        restricted to the free inputs, right-hand side -(F2, P_free,fixed h_fixed) from the same
        matrix-vector product, one LAPACK solve per set (np.linalg.solve over a stack runs the
        same routine per matrix). With ill-conditioned learned thetas a perturbed right-hand
        side would move the solution by cond(P) times the perturbation. Sets with the same
        number of free inputs are solved as one stack; everything else is done once for all.
        """
        g, n = sides.shape
        nx = self.nx
        h = np.where(sides > 0, self._u_hi, np.where(sides < 0, self._u_lo, 0.0))
        Gh = np.zeros((g, n, nx + 1))
        Gh[:, :, nx] = h
        ok = np.ones(g, dtype=bool)
        is_fixed = sides != 0
        n_free = n - np.count_nonzero(is_fixed, axis=1)
        # Per row the free inputs, then the fixed ones, each in increasing order (as np.nonzero).
        order = np.argsort(is_fixed, axis=1, kind="stable")
        for nf in np.unique(n_free).tolist():
            if nf == 0:
                continue
            grp = np.flatnonzero(n_free == nf)
            k = grp.size
            free, fixed = order[grp, :nf], order[grp, nf:]
            rows = free[:, :, None]
            A = self._Pd[rows, free[:, None, :]]  # (k, nf, nf) copies of P, bit-exact
            rhs = np.empty((k, nf, nx + 1))
            rhs[:, :, :-1] = self._F2[free]
            # One matrix-vector product per set (a stacked matmul against a column runs gemv
            # per item, as P_free,fixed @ h_fixed in MPC._region does).
            Pk = self._Pd[rows, fixed[:, None, :]]
            hk = h[grp[:, None], fixed]
            rhs[:, :, -1:] = np.matmul(Pk, hk[:, :, None])
            np.negative(rhs, out=rhs)
            try:
                sol = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:  # find the singular ones
                sol = np.zeros_like(rhs)
                for j in range(k):
                    try:
                        sol[j] = np.linalg.solve(A[j], rhs[j])
                    except np.linalg.LinAlgError:
                        ok[grp[j]] = False
            Gh[grp[:, None], free] = sol
        return Gh, ok

    def _add(self, sides: np.ndarray, keys: list[bytes]) -> np.ndarray:
        """Solve for the new active sets ``sides`` (g, n), store their laws under new ids and
        index them by ``keys``; returns the ids, -1 for singular or non-finite ones. Ids are
        given in order of the number of free inputs, then of ``sides``."""
        n, nx, nu = self.n, self.nx, self.nu
        g = sides.shape[0]
        self._solved += g
        perm = np.argsort(np.count_nonzero(sides == 0, axis=1), kind="stable")
        sg = sides[perm]
        Gh, ok = self._solve(sg)
        # y = -(P U + F2 x) on the fixed inputs; the law holds w = s y there.
        Y = np.matmul(self._Pd, Gh)  # one gemm per set
        Y[:, :, :nx] += self._F2
        free = (sg == 0)[:, :, None]
        w = np.where(free, Gh, -sg[:, :, None] * Y)
        w[:, :, nx] -= np.where(free[:, :, 0], self._mid, 0.0)  # exact if mid = 0
        ok &= np.isfinite(w).all(axis=(1, 2))
        m = int(np.count_nonzero(ok))
        while self._count + m > self._law.shape[0]:
            self._grow()
        r = np.arange(self._count, self._count + m)
        self._count += m
        self._law[r, :, :n] = w[ok].transpose(0, 2, 1)
        self._law[r, :, n:] = Gh[ok, :nu].transpose(0, 2, 1)
        self._fixed[r] = sg[ok] != 0
        self._side[r] = sg[ok]
        ids = np.full(g, -1, dtype=np.int64)
        ids[perm[ok]] = r
        for key, row in zip(keys, ids.tolist(), strict=True):
            self._index[key] = row
        return ids

    def _keys(self, sides: np.ndarray) -> np.ndarray:
        """One fixed-size byte string per active set (k, n): upper and lower bits packed."""
        bits = np.packbits(np.concatenate([sides > 0, sides < 0], axis=1), axis=1)
        return np.ascontiguousarray(bits).view(np.dtype((np.void, bits.shape[1]))).ravel()

    def _lookup(self, sides: np.ndarray) -> np.ndarray:
        """Region ids (k,) of the active sets ``sides`` (k, n) int8, solving the new ones
        together; -1 for singular sets. Loops over distinct sets only."""
        if sides.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        keys = self._keys(sides)
        uniq, first, inv = np.unique(keys, return_index=True, return_inverse=True)
        ids = np.empty(uniq.size, dtype=np.int64)
        index = self._index
        new_j, new_keys = [], []
        for j, key in enumerate(uniq):
            kb = key.tobytes()
            r = index.get(kb)
            if r is None:
                new_j.append(j)
                new_keys.append(kb)
                r = -1
            ids[j] = r
        if new_j:
            ids[new_j] = self._add(sides[first[new_j]], new_keys)
        return ids[inv.ravel()]

    def _successors(self, ids: np.ndarray) -> np.ndarray:
        """Next tick's guess for each region id: its set shifted by one stage (cached)."""
        nxt = self._next[ids]
        missing = nxt < 0
        if missing.any():
            todo = np.unique(ids[missing])
            shifted = self._lookup(self._side[todo][:, self._shift])
            shifted[shifted < 0] = _ALL_FREE
            self._next[todo] = shifted
            nxt[missing] = self._next[ids[missing]]
        return nxt

    # ------------------------------------------------------------------ KKT
    def _evaluate(
        self, ids: np.ndarray, X1: np.ndarray, W: np.ndarray, Z: np.ndarray, T: np.ndarray
    ) -> np.ndarray:
        """Z = (w, u_0) of each member's law at x, and whether its set is a KKT point (k,)."""
        n = self.n
        np.take(self._law, ids, axis=0, out=W, mode="wrap")  # ids are valid; "raise" buffers
        np.matmul(X1[:, None, :], W, out=Z[:, None, :])
        w = Z[:, :n]
        np.abs(w, out=T)
        np.subtract(self._rad, T, out=T)  # free: within the box iff rad - |U - mid| >= 0
        np.copyto(T, w, where=self._fixed.take(ids, axis=0, mode="wrap"))  # fixed: s y >= 0
        return T.min(axis=1) >= 0.0

    def _primal_dual(self, ids: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The members' (U, y) rebuilt from (w, u_0) of their laws ``ids``: U on a free input
        is w + mid, the bound on a fixed one; y is 0 on a free input, s w on a fixed one."""
        w = Z[:, : self.n]
        side = self._side[ids]
        free = side == 0
        U = np.where(free, w + self._mid, np.where(side > 0, self._u_hi, self._u_lo))
        y = np.where(free, 0.0, side * w)
        return U, y

    def _pdas_sides(self, ids: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """The next active sets of the primal-dual active-set rule of ``MPC._side`` from the
        members' (U, y): upper where y + c (U - u_max) > 0, lower where y + c (U - u_min) < 0."""
        return self._rule(*self._primal_dual(ids, Z))

    def _rule(self, U: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Active sets (k, n) int8 of (U, y) by ``MPC._side``'s rule."""
        t = self._c * U
        t += y
        return (t > self._c_hi).view(np.int8) - (t < self._c_lo).view(np.int8)

    def _pdas(
        self, X1: np.ndarray, sides: np.ndarray, budget: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Primal-dual active-set iterations for k members at X1 (k, nx+1) from the sets
        ``sides`` (k, n), at most ``budget`` law evaluations each.

        Returns (ids, Z, evaluations, certified). A member certifies when its law passes the
        KKT check of :meth:`_evaluate`, or when the PDAS rule reproduces its set (the criterion
        of ``MPC._active_set``; the two differ only by the rounding of c U on a free input at
        its bound). A singular set ends a member's iterations uncertified.
        """
        k = X1.shape[0]
        ids = np.zeros(k, dtype=np.int64)
        Z = np.zeros((k, self._law.shape[2]))
        evals = np.zeros(k, dtype=np.int64)
        cert = np.zeros(k, dtype=bool)
        act = np.arange(k)
        for it in range(1, budget + 1):
            new = self._lookup(sides)
            evals[act] = it
            ok = new >= 0
            if not ok.all():
                act, new = act[ok], new[ok]
            m = act.size
            ids[act] = new
            Zp = np.empty((m, Z.shape[1]))
            good = self._evaluate(
                new, X1[act], np.empty((m, *self._law.shape[1:])), Zp, np.empty((m, self.n))
            )
            Z[act] = Zp
            cert[act[good]] = True
            act, new, Zp = act[~good], new[~good], Zp[~good]
            if act.size == 0:
                break
            sides = self._pdas_sides(new, Zp)
            same = (sides == self._side[new]).all(axis=1)
            cert[act[same]] = True
            act, sides = act[~same], sides[~same]
            if act.size == 0:
                break
        return ids, Z, evals, cert

    def _from_neighbours(
        self, pend: np.ndarray, donors: np.ndarray, ids: np.ndarray, X1: np.ndarray, Z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Members ``pend`` whose PDAS from the guess failed try the sets certified this tick by
        their :data:`NEIGHBOURS` nearest certified members ``donors`` (x scaled by its spread):
        a law evaluation each, no new solve; then PDAS from the nearest one's. Updates ``ids``
        and ``Z`` of those that certify; returns (certified (k,), evaluations (k,))."""
        k = pend.size
        ok = np.zeros(k, dtype=bool)
        evals = np.zeros(k, dtype=np.int64)
        if donors.size == 0:
            return ok, evals
        if donors.size > MAX_DONORS:  # an even, deterministic subset
            donors = donors[np.linspace(0, donors.size - 1, MAX_DONORS).astype(np.int64)]
        nx = self.nx
        X = X1[:, :nx]
        spread = X[donors].std(axis=0)
        spread[spread == 0.0] = 1.0
        Xp, Xd = X[pend] / spread, X[donors] / spread
        D = (Xp**2).sum(axis=1)[:, None] - 2.0 * (Xp @ Xd.T) + (Xd**2).sum(axis=1)[None, :]
        K = min(NEIGHBOURS, donors.size)
        near = np.argsort(D, axis=1, kind="stable")[:, :K]
        cand = ids[donors[near]]  # (k, K) region ids
        flat = cand.ravel()
        X1r = np.repeat(X1[pend], K, axis=0)
        Zc = np.empty((k * K, Z.shape[1]))
        good = self._evaluate(
            flat, X1r, np.empty((k * K, *self._law.shape[1:])), Zc, np.empty((k * K, self.n))
        ).reshape(k, K)
        evals += K
        hit = good.any(axis=1)
        first = good.argmax(axis=1)
        rows = np.flatnonzero(hit)
        ids[pend[rows]] = cand[rows, first[rows]]
        Z[pend[rows]] = Zc.reshape(k, K, -1)[rows, first[rows]]
        ok[rows] = True
        rest = np.flatnonzero(~hit)
        if rest.size:
            sides = self._pdas_sides(cand[rest, 0], Zc.reshape(k, K, -1)[rest, 0])
            r_ids, r_Z, r_ev, r_ok = self._pdas(X1[pend[rest]], sides, self.max_iter)
            evals[rest] += r_ev
            win = rest[r_ok]
            ids[pend[win]], Z[pend[win]] = r_ids[r_ok], r_Z[r_ok]
            ok[win] = True
        return ok, evals

    # ------------------------------------------------------------------ rescue
    def _admm_operators(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """Jacobi scaling d = diag(P)^-1/2 and (d P d + (sigma + rho) I)^-1 for every rho."""
        if self._admm is None:  # built at the first rescue
            d = 1.0 / np.sqrt(self._c)
            Ph = d[:, None] * self._Pd * d[None, :]
            eye = np.eye(self.n)
            self._admm = d, [np.linalg.inv(Ph + (ADMM_SIGMA + r) * eye) for r in ADMM_RHOS]
        return self._admm

    def _rescue(
        self, X1: np.ndarray, warm: tuple[np.ndarray, np.ndarray] | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Exact solutions for members whose PDAS from the guess did not certify: batched ADMM
        on the Jacobi-scaled QP (every member shares P, so an iteration is one matmul), one run
        per rho of :data:`ADMM_RHOS` side by side; after each chunk of :data:`ADMM_CHUNK`
        iterations, PDAS from the ADMM iterate (as the MPC polishes OSQP's) for the runs whose
        active set held over the chunk and was not tried before (each try may solve new sets,
        which costs far more than ADMM iterations). ADMM starts from ``warm`` = (U, y), the
        previous tick's exact plan shifted by one stage (as the MPC warm starts OSQP), or zeros.

        Returns (ids, Z, evaluations, certified, ADMM iterations) for the k members.
        """
        d, kinvs = self._admm_operators()
        k, nx = X1.shape[0], self.nx
        ids = np.zeros(k, dtype=np.int64)
        Z = np.zeros((k, self._law.shape[2]))
        evals = np.zeros(k, dtype=np.int64)
        cert = np.zeros(k, dtype=bool)
        qh = (X1[:, :nx] @ self._F2.T) * d  # scaled gradient d * F2 x
        lo, hi = self._u_lo / d, self._u_hi / d
        x0 = np.zeros((k, self.n))
        y0 = np.zeros((k, self.n))
        if warm is not None:
            x0 = warm[0] / d
            y0 = warm[1] * d
        z0 = np.clip(x0, lo, hi)
        runs = [
            (r, kinv, x0.copy(), z0.copy(), y0.copy())
            for r, kinv in zip(ADMM_RHOS, kinvs, strict=True)
        ]
        last = [np.zeros((k, self.n), dtype=np.int8) for _ in runs]  # sets a chunk ago
        tried = [np.full((k, self.n), 2, dtype=np.int8) for _ in runs]  # sets PDAS started from
        tries = [np.zeros(k, dtype=np.int64) for _ in runs]
        act = np.arange(k)
        n_admm = 0
        n_chunks = ADMM_MAX_ITER // ADMM_CHUNK
        for chunk in range(n_chunks + ADMM_STAGGER * (len(runs) - 1)):
            for j, (rho, kinv, x, z, y) in enumerate(runs):
                # Run j joins after j * ADMM_STAGGER chunks: most members certify with the first.
                if act.size == 0 or not 0 <= chunk - j * ADMM_STAGGER < n_chunks:
                    continue
                n_admm += ADMM_CHUNK * act.size
                q = qh[act]
                xa, za, ya = x[act], z[act], y[act]
                for _ in range(ADMM_CHUNK):
                    rhs = ADMM_SIGMA * xa - q + rho * za - ya
                    np.matmul(rhs, kinv, out=xa)
                    np.clip(xa + ya / rho, lo, hi, out=za)
                    ya += rho * (xa - za)
                x[act], z[act], y[act] = xa, za, ya
                sides = self._rule(d * xa, ya / d)
                # PDAS only from a set that held over the chunk and was not tried before, at
                # most RESCUE_TRIES times per run and member (new sets are the costly part).
                go = (last[j][act] == sides).all(axis=1) & (tried[j][act] != sides).any(axis=1)
                go &= tries[j][act] < RESCUE_TRIES
                last[j][act] = sides
                if not go.any():
                    continue
                who = act[go]
                tried[j][who] = sides[go]
                tries[j][who] += 1
                r_ids, r_Z, r_ev, r_ok = self._pdas(X1[who], sides[go], RESCUE_PDAS_ITER)
                evals[who] += r_ev
                win = who[r_ok]
                ids[win], Z[win], cert[win] = r_ids[r_ok], r_Z[r_ok], True
                act = act[~cert[act]]
            if act.size == 0:
                break
        return ids, Z, evals, cert, n_admm

    # ------------------------------------------------------------------ rollout
    def rollout(self, x0s: np.ndarray, n_steps: int = 30) -> BatchRollout:
        """Closed loops x_{i+1} = A x_i + B u_i (a nonlinear plant: its step), u_i = the MPC's
        clipped first input, from each row of ``x0s`` (B, nx), ``n_steps`` ticks each, every
        member starting cold (as after ``MPC.reset()``)."""
        X0 = np.array(x0s, dtype=np.float64, ndmin=2)
        nx, nu, n = self.nx, self.nu, self.n
        if X0.ndim != 2 or X0.shape[1] != nx:
            raise ValueError(f"x0s must have shape (B, {nx}), got {np.shape(x0s)}")
        if not np.isfinite(X0).all():
            raise ValueError("x0s must be finite")
        n_steps = int(n_steps)
        Bn = X0.shape[0]
        solved0 = self._solved
        xs = np.empty((Bn, n_steps + 1, nx))
        us = np.empty((Bn, n_steps, nu))
        xs[:, 0] = X0
        iters = np.zeros((Bn, n_steps), dtype=np.int16)
        fallback_step = np.full(Bn, -1, dtype=np.int64)
        parked = np.zeros(Bn, dtype=bool)
        any_parked = False
        rescued = 0
        n_admm = 0
        # Hot-loop buffers, reused every tick.
        X1 = np.ones((Bn, nx + 1))
        W = np.empty((Bn, nx + 1, n + nu))
        Z = np.empty((Bn, n + nu))
        T = np.empty((Bn, n))
        xa = np.empty((Bn, nx))
        xb = np.empty((Bn, nx))
        ids = np.full(Bn, _ALL_FREE, dtype=np.int64)
        prev = ids  # the certified sets of the previous tick
        for t in range(n_steps):
            if self._count > self.max_regions:  # start the cache afresh, keep the guesses
                guess, solved = self._side[ids], self._side[prev]
                self._clear()
                ids, prev = self._lookup(guess), self._lookup(solved)
                ids[ids < 0] = _ALL_FREE
                ids[parked] = prev[parked] = _PARKED
            X1[:, :nx] = xs[:, t]
            cert = self._evaluate(ids, X1, W, Z, T)
            iters[:, t] = 1
            if any_parked:
                cert |= parked
                iters[parked, t] = 0
            if not cert.all():
                pend = np.flatnonzero(~cert)
                sides = self._pdas_sides(ids[pend], Z[pend])
                same = (sides == self._side[ids[pend]]).all(axis=1)
                pend, sides = pend[~same], sides[~same]
                if pend.size and self.max_iter > 1:
                    r_ids, r_Z, r_ev, ok = self._pdas(X1[pend], sides, self.max_iter - 1)
                    ids[pend], Z[pend] = r_ids, r_Z
                    iters[pend, t] += r_ev
                    pend = pend[~ok]
                if pend.size and self.rescue and NEIGHBOURS > 0:
                    done = ~parked
                    done[pend] = False
                    ok, r_ev = self._from_neighbours(pend, np.flatnonzero(done), ids, X1, Z)
                    iters[pend, t] += r_ev
                    rescued += int(ok.sum())
                    pend = pend[~ok]
                if pend.size and self.rescue:
                    warm = None
                    if t > 0:  # the previous tick's exact plans, shifted by one stage
                        X1p = np.ones((pend.size, nx + 1))
                        X1p[:, :nx] = xs[pend, t - 1]
                        Zp = np.empty((pend.size, n + nu))
                        self._evaluate(
                            prev[pend], X1p, np.empty((pend.size, *W.shape[1:])), Zp, T[pend]
                        )
                        U, y = self._primal_dual(prev[pend], Zp)
                        warm = (U[:, self._shift], y[:, self._shift])
                    r_ids, r_Z, r_ev, ok, n_it = self._rescue(X1[pend], warm)
                    n_admm += n_it
                    rescued += int(ok.sum())
                    ids[pend[ok]], Z[pend[ok]] = r_ids[ok], r_Z[ok]
                    iters[pend, t] += r_ev
                    pend = pend[~ok]
                if pend.size:  # given up: the per-step path redoes these from x_0
                    any_parked = True
                    parked[pend] = True
                    fallback_step[pend] = t
                    ids[pend] = _PARKED
                    Z[pend] = 0.0
                    xs[pend, t] = 0.0
            ut = us[:, t]
            np.clip(Z[:, n:], self._u0_lo, self._u0_hi, out=ut)
            if self._step_batch is not None:  # a nonlinear plant's own step, all at once
                xs[:, t + 1] = self._step_batch(xs[:, t], ut)
            else:
                # x @ A.T + u @ B.T as LinearPlant.step, one small product per member (a gemm
                # over all members would round a row differently depending on the batch size).
                np.matmul(xs[:, t, None, :], self._AT, out=xa[:, None, :])
                np.matmul(ut[:, None, :], self._BT, out=xb[:, None, :])
                np.add(xa, xb, out=xs[:, t + 1])
            if t + 1 < n_steps:
                prev = ids
                ids = self._successors(ids)
        bad = ~np.isfinite(xs).all(axis=2) & ~parked[:, None]
        diverged = bad.any(axis=1)
        fallback_step[diverged] = bad[diverged].argmax(axis=1)
        fallback = parked | diverged
        for i in np.flatnonzero(fallback):
            xs[i], us[i] = self._per_step(X0[i], n_steps)
        return BatchRollout(
            x=xs,
            u=us,
            certified=~fallback,
            fallback=fallback,
            fallback_step=fallback_step,
            iterations=iters,
            new_regions=self._solved - solved0,
            rescued=rescued,
            admm_iterations=n_admm,
        )

    def _per_step(self, x0: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The per-step path for one member: a reset MPC in the loop of
        ``prefmpc_learner.trajectory.simulate`` (which this package cannot import)."""
        if self._mpc is None:
            self._mpc = MPC(self.plant, self.theta, self.horizon)
        mpc = self._mpc
        mpc.reset()
        x = np.empty((n_steps + 1, self.nx))
        u = np.empty((n_steps, self.nu))
        x[0] = x0
        for i in range(n_steps):
            u[i] = mpc(x[i])
            x[i + 1] = self.plant.step(x[i], u[i])
        return x, u
