"""The AL loop (alg:ALloop, alg:poolAL, alg:queryAL) as an ask/tell state machine.

`ALLoop` never simulates or labels by itself: `next_request()` says what it needs next, a
`SimulateRequest` (closed-loop trajectories for (controller, initial state) pairs) or a
`LabelRequest` (preferences of trajectory pairs), and the driver answers with
`tell_trajectory` / `tell_label`, in any order and as results arrive; when every item of the
current request is answered the loop runs on (training happens inside) up to its next
request. `next_request()` returns None once the loop is done. `prefmpc_learner.direct` drives
loops without ROS; the learner node drives the same loop through the graph.

Identifiers: a trajectory is keyed by (controller_id, state_id). C^0 controllers are "c0",
"c1", ...; the states of D^0 then of the pool are "x0", "x1", ...; evaluation states "e0", ...;
a theta learned by loop ``name`` at iteration k is "<name>/k<k>/<start>" with start "random" or
"warm" (paper recipe) or "fit" (prefmpc recipe); a query-synthesis state is "<name>/x<k>"
(candidate states of ``qs_x0="uncertain"``: "<name>/x<k>c<j>"). Keys are unique within a
`Problem`, so a driver may cache trajectories by key across loops.

Documented choices:
- theta^0 is trained on D^0 (paper: from a random start) and evaluated (history entry 0).
- Paper recipe: each iteration k >= 1 trains twice (random start; warm start from
  theta^{k-1}'s parameters) and keeps the candidate with the smaller MAX settling time on the
  evaluation states; ties go to the smaller mean settling time, then to the warm start.
  prefmpc recipe: one certified fit (`prefmpc_learner.recipes.fit_prefmpc`; with its label
  model, of the cost to that model's probabilities on the labelled pairs and the unlabelled
  pool, which QS then simulates too), then with ``policy="search"`` the theta near it, or
  theta^{k-1}, that the label model prefers (`prefmpc_learner.policy_search`, on the
  learner's own model of the plant from the first ``search_states`` pair states, its own
  stream of the loop's generator); the evaluation states are simulated for the record only.
- Query synthesis: x_0^k by `farthest_point` from the initial states of the labeled pairs
  ("farthest"), uniformly in X0 ("uniform"), or ("uncertain") the (state, opponent) of largest
  expected information gain under the bootstrap posterior among ``qs_x0_candidates`` uniform
  states and every controller of C^{k-1} but theta^{k-1}; ("decision") the same with the
  policy search's rivals of theta^{k-1} as opponents too ("<controller>/rival<j>", simulated
  for the query, never in C^k), scored by the expected entropy of the search's comparisons
  after the answer (`LabelModel.expected_pool_entropy` on `Candidate.decision`). Otherwise
  the opponent is drawn uniformly from C^{k-1} minus theta^{k-1} (a pair of identical
  trajectories carries no information); the pair is (T_i opponent, T_j MPC theta^{k-1});
  the kept theta^k joins the controller pool.
- "full" labels D^0 and the whole pool and is learned like iteration 0 and 1 of the others:
  paper, a random start and a warm start from D^0's theta^0, the better on the evaluation
  states kept; prefmpc, one certified fit (history entry 0 only), with ``policy="search"``
  searched ``iterations + 1`` times, each search's pick the next one's incumbent, as an AL
  run's last theta is (the same selection with the same budget).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace

import numpy as np

from prefmpc_learner.blas import one_blas_thread
from prefmpc_learner.distances import distance_matrix, trajectory_matrix
from prefmpc_learner.label_model import profile
from prefmpc_learner.loop_io import (
    ALResult,
    IterationRecord,
    LabelRequest,
    LabelTask,
    SimTask,
    SimulateRequest,
)
from prefmpc_learner.metrics import max_abs_u, settling_time
from prefmpc_learner.policy_search import ExactRuns, refine
from prefmpc_learner.problem import ALConfig, Problem, TrajKey
from prefmpc_learner.recipes import Candidate, expected_pool_entropy, fit_paper, fit_prefmpc
from prefmpc_learner.strategies import (
    STRATEGIES,
    bald,
    farthest_point,
    select_pool,
    select_random,
)
from prefmpc_learner.surrogate import features
from prefmpc_learner.trajectory import Trajectory
from prefmpc_mpc.stability import check_theta
from prefmpc_mpc.theta import Theta

__all__ = ["ALLoop"]

POSTERIOR_KEY = 0xB007
"""Spawn key of the bootstrap's stream under the loop's seed sequence."""
SEARCH_KEY = 0x5EA2C
"""Spawn key of the policy search's stream under the loop's seed sequence."""


def _child_stream(rng: np.random.Generator, key: int) -> np.random.Generator:
    """A generator of its own: a child of ``rng``'s seed sequence at ``key``, built as
    `SeedSequence.spawn` builds children but without counting one (the sequence may be shared
    by several loops). Neither ``rng`` nor its sequence changes, so random sampling picks the
    same pairs whatever the acquisition and the policy."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        raise TypeError("the loop's generator needs a seed sequence (np.random.default_rng)")
    child = np.random.SeedSequence(
        seq.entropy, spawn_key=(*seq.spawn_key, key), pool_size=seq.pool_size
    )
    return np.random.default_rng(child)


class ALLoop:
    """One AL run of ``strategy`` ("random", "pool", "qs", "full") on a `Problem` (ask/tell).

    Args:
        problem: shared data (`prefmpc_learner.problem.make_problem`).
        strategy: one of `STRATEGIES`.
        config: sizes, recipe and training settings (``iterations``, ``n_k``, ``diversity``...).
        rng: this loop's generator (random picks, QS states, initializations; the bootstrap
            draws from a child stream of it).
        name: prefix of this loop's identifiers (default: the strategy name).
    """

    def __init__(
        self,
        problem: Problem,
        strategy: str,
        config: ALConfig,
        rng: np.random.Generator,
        name: str | None = None,
    ) -> None:
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}; choose from {STRATEGIES}")
        self.problem = problem
        self.strategy = strategy
        self.config = config
        self.name = name or strategy
        self._rng = rng
        self._posterior_rng = _child_stream(rng, POSTERIOR_KEY)
        self._search_rng = _child_stream(rng, SEARCH_KEY)
        pair_states = dict.fromkeys(s for pair in (*problem.initial_pairs, *problem.pool_pairs)
                                    for _, s in pair)  # fmt: skip
        self._search_runs = ExactRuns(
            problem.plant,
            np.stack([problem.states[s] for s in pair_states][: config.search_states]),
            config.n_steps,
            config.horizon,
        )
        self.controllers: dict[str, Theta] = dict(problem.controllers)  # C^k
        self.states: dict[str, np.ndarray] = dict(problem.states)
        self.pairs: list[tuple[TrajKey, TrajKey]] = []
        self.labels: dict[int, float] = {}
        self.history: list[IterationRecord] = []
        self._versions: dict[str, int] = {}
        self._rivals: dict[str, Theta] = {}  # the search's rivals QS asked about (not in C^k)
        self._trajs: dict[TrajKey, Trajectory] = {}
        self._feats: dict[TrajKey, np.ndarray] = {}
        self._profiles: dict[TrajKey, np.ndarray] = {}
        self._pool_ids: list[int] = []
        self._wanted: set = set()
        self._pending: SimulateRequest | LabelRequest | None = None
        self._current: Candidate | None = None
        self._new_ids: list[int] = []
        self._geometry: tuple[dict[TrajKey, int], np.ndarray] | None = None
        self._script_iter: Iterator = self._script()
        self._advance()

    # ---- ask / tell -----------------------------------------------------------------------
    def next_request(self) -> SimulateRequest | LabelRequest | None:
        """The items still needed (a request), or None when the loop is finished."""
        if self._pending is None:
            return None
        if isinstance(self._pending, SimulateRequest):
            return SimulateRequest(tuple(t for t in self._pending.tasks if t.key in self._wanted))
        return LabelRequest(tuple(t for t in self._pending.tasks if t.pair_id in self._wanted))

    @property
    def done(self) -> bool:
        return self._pending is None

    def tell_trajectory(self, key: TrajKey, traj: Trajectory) -> None:
        """Answer one `SimTask` of the current request."""
        key = (str(key[0]), str(key[1]))
        if not isinstance(self._pending, SimulateRequest) or key not in self._wanted:
            raise KeyError(f"trajectory {key} was not requested")
        self._trajs[key] = traj
        self._feats[key] = features(traj)
        if self.config.label_model != "none":
            self._profiles[key] = profile([traj], self.problem.C)[0]
        self._wanted.discard(key)
        if not self._wanted:
            self._advance()

    def tell_label(self, pair_id: int, label: float) -> None:
        """Answer one `LabelTask` of the current request (1: first preferred; 0.5: tie)."""
        if not isinstance(self._pending, LabelRequest) or pair_id not in self._wanted:
            raise KeyError(f"label of pair {pair_id} was not requested")
        if not 0.0 <= float(label) <= 1.0:
            raise ValueError(f"label must be in [0, 1], got {label}")
        self.labels[int(pair_id)] = float(label)
        self._wanted.discard(pair_id)
        if not self._wanted:
            self._advance()

    def trajectory(self, key: TrajKey) -> Trajectory:
        """A trajectory the loop has received."""
        return self._trajs[key]

    def result(self) -> ALResult:
        return ALResult(
            name=self.name,
            strategy=self.strategy,
            history=list(self.history),
            pairs=list(self.pairs),
            labels=dict(self.labels),
            controllers=dict(self.controllers),
        )

    # ---- internals --------------------------------------------------------------------------
    def _advance(self) -> None:
        try:
            with one_blas_thread():  # the learning and selection behind the next request
                self._pending = next(self._script_iter)
        except StopIteration:
            self._pending = None

    def _simulate(self, items: list[tuple[str, str]]) -> Iterator[SimulateRequest]:
        tasks, seen = [], set()
        for cid, sid in items:
            key = (cid, sid)
            if key in self._trajs or key in seen:
                continue
            seen.add(key)
            tasks.append(
                SimTask(
                    key=key,
                    theta=self.controllers[cid] if cid in self.controllers else self._rivals[cid],
                    x0=self.states[sid],
                    iteration=self._versions.get(cid, -1),
                    n_steps=self.config.n_steps,
                )
            )
        if tasks:
            self._wanted = {t.key for t in tasks}
            yield SimulateRequest(tuple(tasks))

    def _label(self, pair_ids: list[int]) -> Iterator[LabelRequest]:
        tasks = [LabelTask(i, *self.pairs[i]) for i in pair_ids if i not in self.labels]
        if tasks:
            self._wanted = {t.pair_id for t in tasks}
            yield LabelRequest(tuple(tasks))

    def _add_pairs(self, pairs: Iterable[tuple[TrajKey, TrajKey]]) -> list[int]:
        start = len(self.pairs)
        self.pairs.extend(pairs)
        return list(range(start, len(self.pairs)))

    def _dataset(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ids = sorted(self.labels)
        fT = np.stack([self._feats[self.pairs[i][0]] for i in ids])
        fS = np.stack([self._feats[self.pairs[i][1]] for i in ids])
        return fT, fS, np.array([self.labels[i] for i in ids])

    def _profile_differences(self, pairs: list[tuple[TrajKey, TrajKey]]) -> np.ndarray:
        """The label model's g = profile(second) - profile(first) of ``pairs``."""
        return np.stack([self._profiles[b] - self._profiles[a] for a, b in pairs])

    @property
    def _needs_posterior(self) -> bool:
        """Whether the acquisition scores pairs under a posterior (BALD pool scores, uncertain
        QS states) rather than a point fit."""
        cfg = self.config
        return (self.strategy == "pool" and cfg.acquisition == "bald") or (
            self.strategy == "qs" and cfg.qs_x0 == "uncertain"
        )

    def _candidates(self, k: int) -> dict[str, Candidate]:
        """The fits of iteration k, by start name."""
        fT, fS, y = self._dataset()
        cfg, problem = self.config, self.problem
        if cfg.recipe == "prefmpc":
            extra: dict = {"posterior": self._needs_posterior}
            if cfg.label_model != "none":  # the label model's posterior is its own
                rest = [i for i in self._pool_ids if i not in self.labels]
                unlabelled = None
                if rest:
                    pairs = [self.pairs[i] for i in rest]
                    unlabelled = (np.stack([self._feats[a] for a, _ in pairs]),
                                  np.stack([self._feats[b] for _, b in pairs]),
                                  self._profile_differences(pairs))  # fmt: skip
                labelled = [self.pairs[i] for i in sorted(self.labels)]
                extra = {"profiles": self._profile_differences(labelled),
                         "unlabelled": unlabelled}  # fmt: skip
            fit = fit_prefmpc(cfg, fT, fS, y, problem.A, problem.B, rng=self._posterior_rng,
                              **extra)  # fmt: skip
            if cfg.policy == "search":
                # full's one fit gets the searches of an AL run's last theta, chained the same way
                n_runs = cfg.iterations + 1 if self.strategy == "full" else 1
                incumbent = None if self._current is None else self._current.theta
                for _ in range(n_runs):
                    fit_k = refine(fit, cfg, self._search_runs, self._search_rng, incumbent)
                    incumbent = fit_k.theta
                fit = replace(fit_k, fit={**fit_k.fit, "search_runs": n_runs})
            return {"fit": fit}
        out = {"random": fit_paper(cfg, fT, fS, y, problem.nu, warm=None, rng=self._rng)}
        if self._current is not None:
            out["warm"] = fit_paper(cfg, fT, fS, y, problem.nu, warm=self._current.params,
                                    rng=self._rng)  # fmt: skip
        return out

    def _evaluate(self, cid: str) -> tuple[np.ndarray, np.ndarray]:
        trajs = [self._trajs[(cid, s)] for s in self.problem.eval_states]
        kappa = np.atleast_1d(settling_time(trajs, self.problem.C, self.config.eps))
        return kappa, np.atleast_1d(max_abs_u(trajs))

    def _learn(self, k: int, new_ids: list[int]) -> Iterator:
        """Fit the candidates of iteration k, evaluate them, keep one, record."""
        models = self._candidates(k)
        starts = tuple(models)
        for start, model in models.items():
            cid = f"{self.name}/k{k}/{start}"
            self.controllers[cid] = model.theta
            self._versions[cid] = k
        yield from self._simulate(
            [(f"{self.name}/k{k}/{s}", e) for s in starts for e in self.problem.eval_states]
        )
        scores = {}
        for order, start in enumerate(reversed(starts)):  # warm first: wins full ties
            kappa, umax = self._evaluate(f"{self.name}/k{k}/{start}")
            scores[start] = (int(kappa.max()), float(kappa.mean()), order, kappa, umax)
        best = min(scores, key=lambda s: scores[s][:3])  # the only one under prefmpc
        for start in starts:  # only the kept candidate stays in the controller pool C^k
            if start != best:
                del self.controllers[f"{self.name}/k{k}/{start}"]
        model = self._current = models[best]
        check = check_theta(self.problem, model.theta, self.config.horizon)
        self.history.append(
            IterationRecord(
                iteration=k,
                n_labels=len(self.labels),
                loss=float(model.loss),
                pair_ids=tuple(new_ids),
                eval_settling=scores[best][3],
                eval_max_u=scores[best][4],
                theta=model.theta,
                controller_id=f"{self.name}/k{k}/{best}",
                start=best,
                candidate_max_settling={s: scores[s][0] for s in starts},
                fit=dict(model.fit),
                stability=check.as_dict(),
            )
        )

    def _pool_geometry(self):
        """Rows of the trajectory distance matrix for every D^0 and pool trajectory."""
        if self._geometry is None:
            keys = sorted({key for i in range(len(self.pairs)) for key in self.pairs[i]})
            index = {key: r for r, key in enumerate(keys)}
            F = trajectory_matrix([self._trajs[key] for key in keys])
            self._geometry = index, distance_matrix(F)
        return self._geometry

    def _z(self, pairs: list[tuple[TrajKey, TrajKey]]) -> np.ndarray:
        """The logit of "first preferred" of ``pairs``: (nc,) under the fit, (E, nc) under its
        posterior when the acquisition needs one (`_needs_posterior`). The fit is the label
        model when there is one (its Laplace posterior, E = ``ensemble`` draws), else the cost
        fit, z = sigma(T2) - sigma(T1) (its bootstrap ensemble)."""
        model = self._current
        assert model is not None  # the strategies score pairs only after the first fit
        if model.label_model is not None:
            g = self._profile_differences(pairs)
            if self._needs_posterior:
                return model.label_model.sample_logits(g, self.config.ensemble,
                                                       self._posterior_rng)  # fmt: skip
            return model.label_model.logit(g)
        G = np.stack([self._feats[b] - self._feats[a] for a, b in pairs])
        return G @ model.weights if model.ensemble is None else model.ensemble @ G.T

    def _select(self, k: int, pool_ids: list[int]) -> list[int]:
        cfg = self.config
        assert self._current is not None  # pool scores come after the first fit
        if self.strategy == "random":
            picks = select_random(len(pool_ids), cfg.n_k, self._rng)
        elif cfg.acquisition in ("eer", "decision") and self._current.label_model is not None:
            target = self._current.decision if cfg.acquisition == "decision" else None
            score = self._current.label_model.expected_pool_entropy(
                self._profile_differences([self.pairs[i] for i in pool_ids]), target
            )
            picks = np.argsort(score, kind="stable")[: cfg.n_k]
        elif cfg.acquisition == "eer":
            model = self._current
            fT, fS, _ = self._dataset()
            cT = np.stack([self._feats[self.pairs[i][0]] for i in pool_ids])
            cS = np.stack([self._feats[self.pairs[i][1]] for i in pool_ids])
            score = expected_pool_entropy(fT, fS, cT, cS, model.weights, model.fit["rho"],
                                          self.problem.nu)  # fmt: skip
            picks = np.argsort(score, kind="stable")[: cfg.n_k]
        elif cfg.acquisition == "bald":
            info = bald(self._z([self.pairs[i] for i in pool_ids]))
            picks = np.argsort(-info, kind="stable")[: cfg.n_k]
        else:  # "ud", or "margin": U x D^k with D^k = 1
            index, D = self._pool_geometry()
            rows = lambda ids: np.array(  # noqa: E731
                [[index[self.pairs[i][0]], index[self.pairs[i][1]]] for i in ids], dtype=int
            ).reshape(-1, 2)
            z = self._z([self.pairs[i] for i in pool_ids])
            variant = cfg.diversity if cfg.acquisition == "ud" else "1"
            picks = select_pool(z, D, rows(pool_ids), rows(sorted(self.labels)), cfg.n_k, variant)
        chosen = [pool_ids[int(j)] for j in picks]
        for i in chosen:
            pool_ids.remove(i)
        return chosen

    def _synthesize(self, k: int) -> Iterator[SimulateRequest]:
        """Query synthesis (alg:queryAL): a new state, an opponent vs theta^{k-1}; yields the
        simulations it needs and leaves the new pair's id in ``self._new_ids``."""
        cfg, problem = self.config, self.problem
        current = self.history[-1].controller_id
        choices = [c for c in self.controllers if c != current]
        sid = f"{self.name}/x{k}"
        if cfg.qs_x0 in ("uncertain", "decision"):
            sids = [f"{sid}c{j}" for j in range(cfg.qs_x0_candidates)]
            xs = problem.x0_min + self._rng.random((len(sids), problem.nx)) * (
                problem.x0_max - problem.x0_min
            )
            self.states.update({s: x for s, x in zip(sids, xs, strict=True)})
            model = self._current
            assert model is not None  # QS synthesizes after the first fit
            if cfg.qs_x0 == "decision":  # the search's rivals are opponents too
                rivals = {f"{current}/rival{j}": th for j, th in enumerate(model.rivals)}
                self._rivals.update(rivals)
                choices += list(rivals)
            yield from self._simulate([(c, s) for s in sids for c in (*choices, current)])
            pairs = [((c, s), (current, s)) for s in sids for c in choices]
            if cfg.qs_x0 == "decision" and model.label_model is not None:  # (policy search)
                score = model.label_model.expected_pool_entropy(
                    self._profile_differences(pairs), model.decision
                )
                best = int(np.argmin(score))
            else:
                best = int(np.argmax(bald(self._z(pairs))))
            self._new_ids = self._add_pairs([pairs[best]])
            return
        if cfg.qs_x0 == "uniform":
            x0 = problem.x0_min + self._rng.random(problem.nx) * (problem.x0_max - problem.x0_min)
        else:
            x_data = np.stack([self.states[self.pairs[i][0][1]] for i in sorted(self.labels)])
            x0 = farthest_point(
                x_data, problem.x0_min, problem.x0_max, self._rng, cfg.qs_candidates
            )
        self.states[sid] = x0
        other = choices[int(self._rng.integers(len(choices)))]
        self._new_ids = self._add_pairs([((other, sid), (current, sid))])
        yield from self._simulate([key for i in self._new_ids for key in self.pairs[i]])

    def _script(self) -> Iterator[SimulateRequest | LabelRequest]:
        problem, cfg = self.problem, self.config
        initial = list(problem.initial_pairs)
        labeled = self._add_pairs(initial)
        # QS asks only about its own pairs; with a label model the pool is its unlabelled data
        pool_ids = self._pool_ids = (
            []
            if self.strategy == "qs" and cfg.label_model == "none"
            else self._add_pairs(problem.pool_pairs)
        )
        yield from self._simulate([key for pair in self.pairs for key in pair])
        yield from self._label(labeled)
        if self.strategy == "full":
            if cfg.recipe == "paper":  # theta^0 of D^0: the warm start of full's second fit
                self._current = self._candidates(0)["random"]
            yield from self._label(pool_ids)
            yield from self._learn(0, labeled + pool_ids)
            return
        yield from self._learn(0, labeled)
        for k in range(1, cfg.iterations + 1):
            if self.strategy == "qs":
                yield from self._synthesize(k)
                new_ids = self._new_ids
            else:
                if not pool_ids:
                    return
                new_ids = self._select(k, pool_ids)
            yield from self._label(new_ids)
            yield from self._learn(k, new_ids)
