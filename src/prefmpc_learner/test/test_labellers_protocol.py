"""The labeller protocol: every built-in on any plant, batched scores, person models, the
paper's rule draw for draw as the project's first oracle, user labellers by import path.

data/paper_labels.json holds the answers of the project's first oracle (the paper's rule with
its noisy teachers, as it was before the labellers) to `pairs()` under each of `SETTINGS`."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from prefmpc_learner.labellers.build import make_labeller
from prefmpc_learner.labellers.paper import PreferenceFunction
from prefmpc_learner.labellers.protocol import Labeller, LabellerContext
from prefmpc_learner.labellers.scored import ScoredTaste
from prefmpc_learner.registries import LABELLERS
from prefmpc_learner.trajectory import Trajectory
from prefmpc_plant.model import LinearPlant, oscillating_masses

C = np.hstack([np.eye(3), np.zeros((3, 3))])
EPS = 0.05
N_PAIRS = 2000
N_STEPS = 12
SETTINGS: dict[str, dict] = {
    "exact": {},
    "beta1": {"beta": 1.0, "seed": 1},
    "beta0.3_flip0.1": {"beta": 0.3, "flip_prob": 0.1, "seed": 2},
    "flip0.2": {"flip_prob": 0.2, "seed": 3},
    "band1": {"tie_band": 1.0},
    "band2_beta1_flip0.1": {"tie_band": 2.0, "beta": 1.0, "flip_prob": 0.1, "seed": 4},
}


def _run(rng: np.random.Generator, x0: np.ndarray) -> Trajectory:
    """A run whose outputs decay at a random rate with a random late bump, inputs on a
    coarse grid (so that settling times and max |u| tie often)."""
    rate = rng.uniform(0.3, 0.95)
    t = np.arange(N_STEPS + 1)[:, None]
    x = x0 * rate**t
    bump = rng.integers(0, N_STEPS + 1)
    x[bump:, :3] += rng.choice([0.0, 0.04, 0.08]) * (rate ** (t[bump:] - bump))
    x[0] = x0
    u = rng.integers(-4, 5, size=(N_STEPS, 2)) * 0.5
    return Trajectory(x=x, u=u)


def pairs(seed: int = 2024) -> tuple[list[Trajectory], list[Trajectory]]:
    """``N_PAIRS`` (first, second) runs, each pair from one initial state."""
    rng = np.random.default_rng(seed)
    first, second = [], []
    for _ in range(N_PAIRS):
        x0 = rng.uniform(-0.2, 0.2, size=6)
        first.append(_run(rng, x0))
        second.append(_run(rng, x0))
    return first, second


GOLDEN = json.loads((Path(__file__).parent / "data" / "paper_labels.json").read_text())
PERSONS = LABELLERS.names(tagged="person")


def plant(nx: int, nu: int, ny: int) -> LinearPlant:
    rng = np.random.default_rng(nx * 100 + nu * 10 + ny)
    return LinearPlant(
        A=0.9 * np.eye(nx),
        B=rng.normal(size=(nx, nu)),
        C=rng.normal(size=(ny, nx)),
        Ts=0.1,
        u_min=-np.ones(nu),
        u_max=np.ones(nu),
        x_min=np.full(nx, -np.inf),
        x_max=np.full(nx, np.inf),
        x0_min=-np.ones(nx),
        x0_max=np.ones(nx),
        name="p",
    )


def random_runs(p, n: int, n_steps: int, seed: int) -> list[Trajectory]:
    rng = np.random.default_rng(seed)
    decay = rng.uniform(0.2, 0.99, size=(n, 1, 1)) ** np.arange(n_steps + 1)[None, :, None]
    x = rng.uniform(-1, 1, size=(n, 1, p.nx)) * decay
    u = rng.uniform(-1.2, 1.2, size=(n, n_steps, p.nu)).round(1)
    return [Trajectory(x=xi, u=ui) for xi, ui in zip(x, u, strict=True)]


@pytest.mark.parametrize("shape", [(6, 2, 3), (1, 1, 1), (4, 1, 2), (3, 3, 1)])
@pytest.mark.parametrize("name", LABELLERS.names())
def test_every_builtin_answers_on_any_plant(name, shape):
    p = oscillating_masses() if shape == (6, 2, 3) else plant(*shape)
    context = LabellerContext(p, 0.05, 10, np.random.default_rng(0))
    labeller = make_labeller(name, context)
    assert isinstance(labeller, Labeller)
    runs = random_runs(p, 40, 10, seed=1)
    labels = [labeller.compare(a, b) for a, b in zip(runs[::2], runs[1::2], strict=True)]
    assert set(labels) <= {0.0, 0.5, 1.0}
    description = labeller.describe()
    assert {"name", "summary", "band", "held_out"} <= set(description)
    assert description["band"] is None or description["band"]["kind"] in ("norm", "per_output")
    # the batched score is the score run by run
    assert isinstance(labeller, ScoredTaste)
    batch = labeller.score(runs)
    assert batch.shape == (40,)
    np.testing.assert_allclose(batch, [labeller.score(r) for r in runs], rtol=1e-12)
    x, u = np.stack([r.x for r in runs]), np.stack([r.u for r in runs])
    np.testing.assert_allclose(labeller.score_arrays(x, u), batch, rtol=1e-12)


def test_the_held_out_tastes_are_marked_in_the_registry_and_their_description():
    context = LabellerContext(oscillating_masses(), 0.05, 30, np.random.default_rng(0))
    for entry in LABELLERS:
        if entry.name in PERSONS:
            continue
        held_out = make_labeller(entry.name, context).describe()["held_out"]
        assert held_out == ("held_out" in entry.tags) == entry.summary.startswith("[held out]")
    assert (
        sum(
            make_labeller(n, context).describe()["held_out"]
            for n in LABELLERS.names()
            if n not in PERSONS
        )
        >= 3
    )


@pytest.mark.parametrize("setting", SETTINGS)
def test_the_paper_rule_answers_as_the_first_oracle_draw_for_draw(setting):
    options = dict(SETTINGS[setting])
    seed = options.pop("seed", 0)
    first, second = pairs()
    context = LabellerContext(oscillating_masses(), EPS, 12, np.random.default_rng(seed), options)
    labeller = make_labeller("paper", context)
    labels = "".join(str(int(labeller.compare(a, b))) for a, b in zip(first, second, strict=True))
    assert labels == GOLDEN[setting]
    assert np.array_equal(labeller.C, C)


def test_the_paper_rule_vectorized_is_the_pairwise_one():
    kT, kS = np.full(20000, 3), np.full(20000, 4)  # dk = 1
    a = PreferenceFunction(C, beta=2.0, rng=np.random.default_rng(7)).compare_scores(kT, 0, kS, 0)
    assert a.mean() == pytest.approx(1 / (1 + np.exp(-2.0)), abs=0.01)
    tie = PreferenceFunction(C, beta=2.0, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(tie.compare_scores(kT, 0.1, kT, 0.2), 1.0)


def test_bradley_terry_temperature_is_in_the_tastes_jnds():
    """One temperature means the same on every taste: at one JND apart the better run wins
    sigmoid(1/T) of the time, whether the JND is a step or 10% of a cost."""
    p = oscillating_masses()
    for name, options in (("paper", {}), ("state_heavy", {})):
        context = LabellerContext(
            p, EPS, 12, np.random.default_rng(3), {"taste": name, "temperature": 2.0, **options}
        )
        labeller = make_labeller("bradley_terry", context)
        assert isinstance(labeller, ScoredTaste)
        s = np.full(20000, 10.0)
        worse = s + 1.0 if labeller.scale.kind == "additive" else s * 1.1
        p1 = labeller.compare_keys(s, None, worse, None).mean()
        assert p1 == pytest.approx(1 / (1 + np.exp(-0.5)), abs=0.01), name


def test_a_person_inconsistent_on_near_ties_flips_a_coin_there_only():
    context = LabellerContext(
        oscillating_masses(),
        EPS,
        12,
        np.random.default_rng(5),
        {"taste": "weighted_settling", "band": 1.0},
    )
    labeller = make_labeller("near_tie", context)
    assert isinstance(labeller, ScoredTaste)
    s = np.full(20000, 10.0)
    near = labeller.compare_keys(s, None, s + 1.0, None)
    far = labeller.compare_keys(s, None, s + 1.5, None)
    assert near.mean() == pytest.approx(0.5, abs=0.02)
    assert far.min() == 1.0
    with pytest.raises(ValueError, match="person model, not a taste"):
        make_labeller(
            "near_tie",
            LabellerContext(
                oscillating_masses(), EPS, 12, np.random.default_rng(0), {"taste": "bradley_terry"}
            ),
        )


def test_the_person_model_draws_one_array_per_step_in_a_fixed_order():
    s = np.zeros(1000)
    flips = PreferenceFunction(C, flip_prob=0.3, rng=np.random.default_rng(9))
    first_draw = np.random.default_rng(9).random(1000)
    expected = np.where(first_draw < 0.3, 0.0, 1.0)
    np.testing.assert_array_equal(flips.compare_keys(s, s, s + 5.0, s), expected)
    # with Bradley-Terry on (and sure at 5 steps), its draw comes first, the flips' second
    both = PreferenceFunction(C, beta=50.0, flip_prob=0.3, rng=np.random.default_rng(9))
    rng = np.random.default_rng(9)
    rng.random(1000)
    expected = np.where(rng.random(1000) < 0.3, 0.0, 1.0)
    np.testing.assert_array_equal(both.compare_keys(s, s, s + 5.0, s), expected)


EXAMPLES = Path(__file__).resolve().parents[3] / "docs" / "examples"


@pytest.fixture
def examples_on_path(monkeypatch):
    """The docs' example labeller (docs/examples/quiet_outputs.py) importable, and a module of
    broken ones."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    broken = types.ModuleType("broken_labellers")
    broken.NOT_A_FACTORY = 3  # type: ignore[attr-defined]
    broken.returns_none = lambda context: None  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "broken_labellers", broken)


@pytest.mark.usefixtures("examples_on_path")
def test_a_user_labeller_plugs_in_by_import_path():
    context = LabellerContext(
        oscillating_masses(), EPS, 12, np.random.default_rng(0), {"output": "p2"}
    )
    labeller = make_labeller("quiet_outputs:make", context)
    runs = random_runs(oscillating_masses(), 2, 12, seed=4)
    assert labeller.compare(runs[0], runs[1]) in (0.0, 1.0, 0.5)
    assert labeller.describe()["name"] == "quiet_outputs"


@pytest.mark.parametrize(
    ("spec", "reason"),
    [
        ("no_such_taste", "unknown labeller 'no_such_taste': choose from paper"),
        ("quiet_outputs:nothing", "has no 'nothing'"),
        ("no_such_module:make", "cannot import 'no_such_module'"),
        ("broken_labellers:NOT_A_FACTORY", "neither a factory nor a labeller"),
        ("broken_labellers:returns_none", "its factory returned None"),
        (3, "give a name, an import path or a labeller object"),
    ],
)
@pytest.mark.usefixtures("examples_on_path")
def test_a_labeller_that_cannot_be_made_is_a_clear_error(spec, reason):
    context = LabellerContext(oscillating_masses(), EPS, 12, np.random.default_rng(0))
    with pytest.raises(ValueError, match=reason):
        make_labeller(spec, context)
