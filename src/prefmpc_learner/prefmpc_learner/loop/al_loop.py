"""The AL loop (alg:ALloop) as an ask/tell state machine, generic over its parts.

`ALLoop` never simulates or labels by itself: `next_request()` says what it needs next, a
`SimulateRequest` (closed-loop trajectories for (controller, initial state) pairs) or a
`LabelRequest` (preferences of trajectory pairs), and the driver answers with
`tell_trajectory` / `tell_label`, in any order and as results arrive; when every item of the
current request is answered the loop runs on (training happens inside) up to its next
request. `next_request()` returns None once the loop is done. `prefmpc_learner.loop.drive`
drives loops without ROS; the learner node drives the same loop through the graph.

The loop names no strategy: its `Strategy` (`loop.strategies`) says which pairs to ask
(random, pool-based with an `Acquisition`, query synthesis with a state rule, all of them),
its `Recipe` (`loop.recipes`) how a theta is learned from the labels. Both are registered
by name (`prefmpc_learner.registries`) and use the loop's public methods below.

Identifiers: a trajectory is keyed by (controller_id, state_id). C^0 controllers are "c0",
"c1", ...; the states of D^0 then of the pool are "x0", "x1", ...; evaluation states "e0", ...;
a theta learned by loop ``name`` at iteration k is "<name>/k<k>/<start>" with the recipe's
start names ("random" and "warm" for the paper's, "fit" for prefmpc's); a query-synthesis
state is "<name>/x<k>" (candidate states: "<name>/x<k>c<j>"). Keys are unique within a
`Problem`, so a driver may cache trajectories by key across loops.

Documented choices:

- theta^0 is trained on D^0 and evaluated (history entry 0).
- Each iteration the recipe offers one or more candidates; each is simulated on the
  evaluation states (for the record, and for the paper recipe's choice), the recipe keeps
  one, and only the kept theta stays in the controller pool C^k.
- Withdrawals (`ALLoop.withdraw`): a label taken back leaves the dataset and its pair is asked
  again, in the label round that is open (the loop waits for labels) or, when none is (the loop
  fits, evaluates, selects or simulates), in the next one, as it opens (after its selection:
  a withdrawal that arrives anywhere between two rounds changes the same state, so a resumed
  run that replays it ends as the uninterrupted one). The fit at that round's end is the refit
  without it (and with the pair's new answer). The history keeps every entry as it was made;
  an entry's ``n_labels`` counts the labels its fit used; `ALLoop.withdrawals` lists each
  withdrawal. Once the last label round is complete nothing would be fitted again, and a
  withdrawal is refused; so it is for a strategy that cannot forget a label (the peers).
- Random streams: the loop's generator ``rng`` (random picks, QS states, the paper's
  initializations); the bootstrap and the policy search draw from child streams of it
  (`POSTERIOR_KEY`, `SEARCH_KEY`), so random sampling picks the same pairs whatever the
  acquisition and the policy.
"""

from __future__ import annotations

from collections.abc import Generator, Iterable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.special import expit

from prefmpc_learner.blas import one_blas_thread
from prefmpc_learner.config.al_config import ALConfig
from prefmpc_learner.fit.candidate import Candidate
from prefmpc_learner.fit.features import ProfileLayout
from prefmpc_learner.fit.policy_search import ExactRuns
from prefmpc_learner.fit.surrogate import features
from prefmpc_learner.loop.distances import distance_matrix, trajectory_matrix
from prefmpc_learner.loop.problem import Problem, TrajKey
from prefmpc_learner.loop.progress import favoured
from prefmpc_learner.loop.requests import (
    ALResult,
    IterationRecord,
    LabelRequest,
    LabelTask,
    SimTask,
    SimulateRequest,
    Withdrawal,
)
from prefmpc_learner.metrics import max_abs_u, settling_time
from prefmpc_learner.registries import RECIPES, STRATEGIES
from prefmpc_learner.trajectory import Trajectory
from prefmpc_mpc.stability import check_theta
from prefmpc_mpc.theta import Theta

if TYPE_CHECKING:
    from prefmpc_learner.loop.recipes.base import Recipe
    from prefmpc_learner.loop.strategies.base import Strategy

__all__ = [
    "CHECK_KEY",
    "FINAL_CHECK",
    "POSTERIOR_KEY",
    "SEARCH_KEY",
    "ALLoop",
    "Steps",
    "WithdrawalError",
]

POSTERIOR_KEY = 0xB007
"""Spawn key of the bootstrap's stream under the loop's seed sequence."""
SEARCH_KEY = 0x5EA2C
"""Spawn key of the policy search's stream under the loop's seed sequence."""
CHECK_KEY = 0xC4EC
"""Spawn key of the final check's states under the loop's seed sequence."""
FINAL_CHECK = "final_check"
"""The ``start`` of the history entry the final check makes."""

Steps = Generator[SimulateRequest | LabelRequest, None, Any]
"""A part of the loop's script: yields requests, may return a value (`yield from`)."""


class WithdrawalError(ValueError):
    """A label that cannot be taken back; the text says why."""


def _child_stream(rng: np.random.Generator, key: int) -> np.random.Generator:
    """A generator of its own: a child of ``rng``'s seed sequence at ``key``, built as
    `SeedSequence.spawn` builds children but without counting one (the sequence may be shared
    by several loops). Neither ``rng`` nor its sequence changes."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        raise TypeError("the loop's generator needs a seed sequence (np.random.default_rng)")
    child = np.random.SeedSequence(
        seq.entropy, spawn_key=(*seq.spawn_key, key), pool_size=seq.pool_size
    )
    return np.random.default_rng(child)


class ALLoop:
    """One AL run of a strategy on a `Problem` (ask/tell).

    Args:
        problem: shared data (`prefmpc_learner.loop.problem.make_problem`).
        strategy: a registered strategy name ("random", "pool", "qs", "full", or an import
            path) or a `Strategy` instance.
        config: the run's settings (`ALConfig`).
        rng: this loop's generator (random picks, QS states, initializations; the bootstrap
            and the search draw from child streams of it).
        name: prefix of this loop's identifiers (default: the strategy name).
    """

    def __init__(
        self,
        problem: Problem,
        strategy: str | Strategy,
        config: ALConfig,
        rng: np.random.Generator,
        name: str | None = None,
    ) -> None:
        selection: Strategy = (
            STRATEGIES.load(strategy)(config) if isinstance(strategy, str) else strategy
        )
        label = strategy if isinstance(strategy, str) else selection.name
        self.problem = problem
        self.strategy = label
        self.selection = selection
        self.config = config
        self.name = name or label
        self.rng = rng
        self.posterior_rng = _child_stream(rng, POSTERIOR_KEY)
        self.search_rng = _child_stream(rng, SEARCH_KEY)
        self.recipe: Recipe = RECIPES.load(config.fit.recipe)(config)
        self.needs_posterior = selection.needs_posterior(config)
        """Whether the strategy scores pairs under a posterior (BALD pool scores, uncertain QS
        states) rather than a point fit: the recipe then fits one."""
        pair_states = dict.fromkeys(s for pair in (*problem.initial_pairs, *problem.pool_pairs)
                                    for _, s in pair)  # fmt: skip
        sizes = config.sizes
        self.layout = ProfileLayout(sizes.n_steps, problem.C.shape[0], problem.nu)
        """The blocks of the runs' profiles, what a label model sees (`fit.features`)."""
        self.search_runs = ExactRuns(
            problem.plant,
            np.stack([problem.states[s] for s in pair_states][: config.search.search_states]),
            self.layout,
            sizes.horizon,
        )
        self.controllers: dict[str, Theta] = dict(problem.controllers)  # C^k
        self.states: dict[str, np.ndarray] = dict(problem.states)
        self.pairs: list[tuple[TrajKey, TrajKey]] = []
        self.labels: dict[int, float] = {}
        self.history: list[IterationRecord] = []
        self.versions: dict[str, int] = {}
        self.rivals: dict[str, Theta] = {}  # thetas simulated for a query, never in C^k
        self.pool_ids: list[int] = []
        """The pool's pair ids (labelled or not): the unlabelled data of a label model."""
        self.current: Candidate | None = None
        """The theta kept last (None before theta^0)."""
        self._trajs: dict[TrajKey, Trajectory] = {}
        self._feats: dict[TrajKey, np.ndarray] = {}
        self._profiles: dict[TrajKey, np.ndarray] = {}
        self._wanted: set = set()
        self._pending: SimulateRequest | LabelRequest | None = None
        self._geometry: tuple[dict[TrajKey, int], np.ndarray] | None = None
        self.withdrawals: list[Withdrawal] = []
        self.rounds_opened = 0
        """Label rounds opened so far (round 0: D^0)."""
        self._deferred: list[int] = []  # withdrawn between rounds: dropped as the next opens
        self._asked_again: set[int] = set()  # withdrawn, not labelled again yet
        self._closed = False  # the last label round is complete
        self._script_iter: Iterator = selection.script(self)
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
        if self.config.fit.label_model != "none":
            self._profiles[key] = self.layout.of_trajectories([traj], self.problem.C)[0]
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
        self._asked_again.discard(int(pair_id))
        self._wanted.discard(pair_id)
        if not self._wanted:
            self._advance()

    def withdraw_refusal(self, pair_id: int) -> str | None:
        """Why the label of ``pair_id`` cannot be taken back now, or None if it can."""
        if (reason := self.selection.withdraw_refusal()) is not None:
            return reason
        if self._closed or self._pending is None:
            return "the run has had its last label round: nothing would be fitted again"
        if pair_id in self._asked_again:
            return f"pair {pair_id} is withdrawn already and asked again"
        if pair_id not in self.labels:
            return f"pair {pair_id} has no label"
        return None

    def withdraw(self, pair_id: int) -> int:
        """Take back the label of ``pair_id`` (see the module docstring: when it takes
        effect); returns the label round the pair is asked again in. WithdrawalError if it
        cannot be (`withdraw_refusal`)."""
        if (reason := self.withdraw_refusal(pair_id)) is not None:
            raise WithdrawalError(reason)
        if isinstance(self._pending, LabelRequest):  # a round is open: the pair joins it
            round_k = self.rounds_opened - 1
            label = self.labels.pop(pair_id)
            self._wanted.add(pair_id)
            if all(task.pair_id != pair_id for task in self._pending.tasks):
                task = LabelTask(pair_id, *self.pairs[pair_id])
                self._pending = LabelRequest((*self._pending.tasks, task))
        else:
            round_k, label = self.rounds_opened, self.labels[pair_id]
            self._deferred.append(pair_id)
        self._asked_again.add(pair_id)
        self.withdrawals.append(Withdrawal(pair_id, label, round_k))
        return round_k

    @property
    def withdrawn_waiting(self) -> bool:
        """Whether a withdrawn pair waits for the next label round to open."""
        return bool(self._deferred)

    def preference_probability(self, pair_id: int) -> float | None:
        """The current fit's probability that the first trajectory of ``pair_id`` is the
        preferred one, as it would predict the answer before asking (None before a first
        fit). Draws nothing: the run is the same whether it is asked or not."""
        model = self.current
        if model is None:
            return None
        first, second = self.pairs[pair_id]
        if model.label_model is not None:
            z = model.label_model.logit(self.profile_differences([(first, second)]))[0]
        else:
            z = (self._feats[second] - self._feats[first]) @ model.weights
        return float(expit(z))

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
            withdrawals=list(self.withdrawals),
        )

    # ---- the steps a strategy's script is made of -------------------------------------------
    def simulate(self, items: Iterable[TrajKey]) -> Steps:
        """Ask for the trajectories of ``items`` (controller id, state id) not yet received
        (a controller of C^k or a rival)."""
        tasks, seen = [], set()
        for cid, sid in items:
            key = (cid, sid)
            if key in self._trajs or key in seen:
                continue
            seen.add(key)
            tasks.append(
                SimTask(
                    key=key,
                    theta=self.controllers[cid] if cid in self.controllers else self.rivals[cid],
                    x0=self.states[sid],
                    iteration=self.versions.get(cid, -1),
                    n_steps=self.config.sizes.n_steps,
                )
            )
        if tasks:
            self._wanted = {t.key for t in tasks}
            yield SimulateRequest(tuple(tasks))

    def label(self, pair_ids: Iterable[int], last: bool = False) -> Steps:
        """One label round: ask for the labels of the pairs ``pair_ids`` not yet labelled and
        of the pairs withdrawn since the last round (their labels dropped now); ``last``: no
        round follows (a withdrawal is refused once it is complete)."""
        self.rounds_opened += 1
        again, self._deferred = self._deferred, []
        for i in again:
            del self.labels[i]
        ids = dict.fromkeys([*pair_ids, *again])
        tasks = [LabelTask(i, *self.pairs[i]) for i in ids if i not in self.labels]
        if tasks:
            self._wanted = {t.pair_id for t in tasks}
            yield LabelRequest(tuple(tasks))
        self._closed = last

    def add_pairs(self, pairs: Iterable[tuple[TrajKey, TrajKey]]) -> list[int]:
        """Append pairs to the loop's pairs; their ids."""
        start = len(self.pairs)
        self.pairs.extend(pairs)
        return list(range(start, len(self.pairs)))

    def start(self, with_pool: bool, last: bool = False) -> Steps:
        """D^0 (and the pool, ``with_pool``): added, simulated, D^0 labelled (``last``: the
        run's only label round). Returns (D^0's pair ids, the pool's)."""
        labeled = self.add_pairs(self.problem.initial_pairs)
        if with_pool:
            self.pool_ids = self.add_pairs(self.problem.pool_pairs)
        yield from self.simulate([key for pair in self.pairs for key in pair])
        yield from self.label(labeled, last=last)
        return labeled, self.pool_ids

    def learn(self, k: int, new_ids: list[int], searches: int = 1) -> Steps:
        """Fit the recipe's candidates of iteration k, evaluate them, keep one, record."""
        n_labels = len(self.labels)  # what the fit used (a withdrawal may come meanwhile)
        models = self.recipe.candidates(self, k, searches)
        starts = tuple(models)
        for start, model in models.items():
            cid = f"{self.name}/k{k}/{start}"
            self.controllers[cid] = model.theta
            self.versions[cid] = k
        yield from self.simulate(
            [(f"{self.name}/k{k}/{s}", e) for s in starts for e in self.problem.eval_states]
        )
        scores = {s: self.evaluate(f"{self.name}/k{k}/{s}") for s in starts}
        best = self.recipe.choose(scores)
        for start in starts:  # only the kept candidate stays in the controller pool C^k
            if start != best:
                del self.controllers[f"{self.name}/k{k}/{start}"]
        model = self.current = models[best]
        check = check_theta(self.problem, model.theta, self.config.sizes.horizon)
        kappa, umax = scores[best]
        self.history.append(
            IterationRecord(
                iteration=k,
                n_labels=n_labels,
                loss=float(model.loss),
                pair_ids=tuple(new_ids),
                eval_settling=kappa,
                eval_max_u=umax,
                theta=model.theta,
                controller_id=f"{self.name}/k{k}/{best}",
                start=best,
                candidate_max_settling={s: int(scores[s][0].max()) for s in starts},
                fit=dict(model.fit),
                stability=check.as_dict(),
            )
        )

    def final_check(self) -> Steps:
        """The final check (``sizes.final_check`` = n answers, 0: none): the learned MPC and
        the C^0 member the answers favour (`progress.favoured`, the page's "best of C^0") run
        from n new states (their own stream, `CHECK_KEY`), each pair asked once, the learned
        run first on even states; the learned MPC stays unless it wins fewer than half, else
        that member is published (a history entry with ``start`` `FINAL_CHECK` and the tally
        in its ``fit``). A guard against a label model that a policy search exploited: the
        answers judge the two controllers themselves. Nothing is fitted on these answers; a
        label withdrawn before this round is asked again in it and kept, not refitted. No
        check without a learned MPC or a favoured member (no C^0 pair labelled)."""
        n = self.config.sizes.final_check
        last = self.history[-1] if self.history else None
        rival = favoured(self.pairs, self.labels, self.problem.controllers)
        if n == 0 or last is None or rival is None:
            return
        learned = last.controller_id
        x0 = self.problem.plant.sample_x0(_child_stream(self.rng, CHECK_KEY), n)
        pairs = []
        for j in range(n):
            sid = f"{self.name}/f{j}"
            self.states[sid] = np.asarray(x0[j], dtype=float)
            sides = ((learned, sid), (rival, sid))
            pairs.append(sides if j % 2 == 0 else sides[::-1])
        ids = self.add_pairs(pairs)
        yield from self.simulate([key for pair in pairs for key in pair])
        yield from self.label(ids, last=True)
        wins = sum(self.labels[i] if self.pairs[i][0][0] == learned else 1.0 - self.labels[i]
                   for i in ids)  # fmt: skip
        kept = learned if wins >= n / 2 else rival
        theta = self.controllers[kept]
        yield from self.simulate([(kept, e) for e in self.problem.eval_states])
        kappa, umax = self.evaluate(kept)
        check = check_theta(self.problem, theta, self.config.sizes.horizon)
        tally = {"learned": learned, "rival": rival, "states": n, "learned_wins": float(wins),
                 "kept": "learned" if kept == learned else "rival"}  # fmt: skip
        self.history.append(
            IterationRecord(
                iteration=last.iteration,
                n_labels=len(self.labels),
                loss=last.loss,
                pair_ids=tuple(ids),
                eval_settling=kappa,
                eval_max_u=umax,
                theta=theta,
                controller_id=kept,
                start=FINAL_CHECK,
                candidate_max_settling={FINAL_CHECK: int(kappa.max())},
                fit={**last.fit, FINAL_CHECK: tally},
                stability=check.as_dict(),
            )
        )

    # ---- what the parts read ----------------------------------------------------------------
    def evaluate(self, cid: str) -> tuple[np.ndarray, np.ndarray]:
        """Settling times and max |u| of controller ``cid`` on the evaluation states."""
        trajs = [self._trajs[(cid, s)] for s in self.problem.eval_states]
        kappa = np.atleast_1d(settling_time(trajs, self.problem.C, self.config.sizes.eps))
        return kappa, np.atleast_1d(max_abs_u(trajs))

    def dataset(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(phi of first runs, phi of second runs, labels) of the labelled pairs, by pair id."""
        ids = sorted(self.labels)
        fT = np.stack([self._feats[self.pairs[i][0]] for i in ids])
        fS = np.stack([self._feats[self.pairs[i][1]] for i in ids])
        return fT, fS, np.array([self.labels[i] for i in ids])

    def features(self, pair_ids: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
        """(phi of first runs, phi of second runs) of ``pair_ids``."""
        ids = list(pair_ids)
        return (np.stack([self._feats[self.pairs[i][0]] for i in ids]),
                np.stack([self._feats[self.pairs[i][1]] for i in ids]))  # fmt: skip

    def profile_differences(self, pairs: list[tuple[TrajKey, TrajKey]]) -> np.ndarray:
        """The label model's g = profile(second) - profile(first) of ``pairs``."""
        return np.stack([self._profiles[b] - self._profiles[a] for a, b in pairs])

    def logits(self, pairs: list[tuple[TrajKey, TrajKey]]) -> np.ndarray:
        """The logit of "first preferred" of ``pairs``: (nc,) under the fit, (E, nc) under its
        posterior when the strategy needs one (`needs_posterior`). The fit is the label model
        when there is one (its Laplace posterior, E = ``ensemble`` draws), else the cost fit,
        z = sigma(T2) - sigma(T1) (its bootstrap ensemble)."""
        model = self.current
        assert model is not None  # the strategies score pairs only after the first fit
        if model.label_model is not None:
            g = self.profile_differences(pairs)
            if self.needs_posterior:
                return model.label_model.sample_logits(g, self.config.fit.ensemble,
                                                       self.posterior_rng)  # fmt: skip
            return model.label_model.logit(g)
        G = np.stack([self._feats[b] - self._feats[a] for a, b in pairs])
        return G @ model.weights if model.ensemble is None else model.ensemble @ G.T

    def pool_geometry(self) -> tuple[dict[TrajKey, int], np.ndarray]:
        """Rows of the trajectory distance matrix for every D^0 and pool trajectory."""
        if self._geometry is None:
            keys = sorted({key for i in range(len(self.pairs)) for key in self.pairs[i]})
            index = {key: r for r, key in enumerate(keys)}
            F = trajectory_matrix([self._trajs[key] for key in keys])
            self._geometry = index, distance_matrix(F)
        return self._geometry

    # ---- internals --------------------------------------------------------------------------
    def _advance(self) -> None:
        try:
            with one_blas_thread():  # the learning and selection behind the next request
                self._pending = next(self._script_iter)
        except StopIteration:
            self._pending = None
