"""The suite's tastes on hand-made runs: each score and each answer as its formula says."""

from __future__ import annotations

import numpy as np
import pytest

from prefmpc_learner.labellers.build import make_labeller
from prefmpc_learner.labellers.protocol import LabellerContext
from prefmpc_learner.trajectory import Trajectory
from prefmpc_plant.model import LinearPlant

N = 6
EPS = 0.05


def two_output_plant() -> LinearPlant:
    """x = (y1, y2, v), u = (u1,); X0 = |y| <= 0.2, |v| <= 0.1; |u| <= 2."""
    return LinearPlant(
        A=np.eye(3),
        B=np.ones((3, 1)),
        C=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
        Ts=0.1,
        u_min=[-2.0],
        u_max=[2.0],
        x_min=[-np.inf] * 3,
        x_max=[np.inf] * 3,
        x0_min=[-0.2, -0.2, -0.1],
        x0_max=[0.2, 0.2, 0.1],
        name="two_outputs",
    )


PLANT = two_output_plant()


def taste(name: str, **options):
    context = LabellerContext(PLANT, EPS, N, np.random.default_rng(0), options)
    return make_labeller(name, context)


def run(y1, y2, u=None, v=None) -> Trajectory:
    """A run of N steps with outputs y1, y2 (N+1 values each) and input u (N values)."""
    x = np.stack([y1, y2, np.zeros(N + 1) if v is None else v], axis=1).astype(float)
    u = np.zeros(N) if u is None else np.asarray(u, dtype=float)
    return Trajectory(x=x, u=u[:, None])


#            t = 0    1    2    3    4    5    6
SETTLE_2 = [0.1, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
SETTLE_4 = [0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0]
NEVER = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]


def test_output_settling_reads_only_its_output():
    a, b = run(SETTLE_2, NEVER), run(SETTLE_4, SETTLE_2)
    first, second = taste("output_settling"), taste("output_settling", output="y2")
    assert (first.score(a), first.score(b)) == (2.0, 4.0)
    assert (second.score(a), second.score(b)) == (6.0, 2.0)
    assert first.compare(a, b) == 1.0
    assert second.compare(a, b) == 0.0
    assert taste("output_settling", output=1).score(a) == 6.0
    assert first.describe()["band"] == {
        "kind": "per_output",
        "eps": EPS,
        "outputs": [0],
        "caption": "|y1| <= 0.05",
    }


def test_output_settling_ties_break_by_max_u_then_tie():
    gentle, hard = run(SETTLE_2, NEVER, u=[0.5] * N), run(SETTLE_2, SETTLE_2, u=[-1.0] * N)
    labeller = taste("output_settling")
    assert labeller.compare(gentle, hard) == 1.0
    assert labeller.compare(hard, gentle) == 0.0
    assert labeller.compare(gentle, gentle) == 0.5


@pytest.mark.parametrize("output", [2, -1, "y3", 0.5, True])
def test_output_settling_refuses_an_output_the_plant_has_not(output):
    with pytest.raises(ValueError, match=r"output_settling.*neither an index"):
        taste("output_settling", output=output)


def test_weighted_settling_is_the_weighted_mean_of_the_outputs_settling():
    a = run(SETTLE_2, SETTLE_4)
    assert taste("weighted_settling").score(a) == 3.0
    assert taste("weighted_settling", weights=[1.0, 3.0]).score(a) == pytest.approx(3.5)
    with pytest.raises(ValueError, match="weights must be 2 numbers"):
        taste("weighted_settling", weights=[1.0])
    with pytest.raises(ValueError, match="weights must be 2 numbers"):
        taste("weighted_settling", weights="heavy")


def test_quadratic_costs_weigh_scaled_states_and_inputs():
    # scales: |y| <= 0.2, |v| <= 0.1, |u| <= 2; x_0 is left out
    y1 = [0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0]
    v = [0.0, 0.1, 0.1, 0.0, 0.0, 0.0, 0.0]
    a = run(y1, [0.0] * (N + 1), u=[2.0, 0, 0, 0, 0, 0], v=v)
    states, inputs = 1.0 + 2.0, 1.0  # sum_{t>=1} ||x_t / s_x||^2 and sum ||u_t / s_u||^2
    assert taste("state_heavy").score(a) == pytest.approx(states + 1e-3 * inputs)
    assert taste("input_heavy").score(a) == pytest.approx(states + 1e3 * inputs)
    assert taste("state_heavy", input_weight=2.0).score(a) == pytest.approx(states + 2 * inputs)
    with pytest.raises(ValueError, match="state_weight must be a number > 0"):
        taste("state_heavy", state_weight=0.0)


def test_relative_motion_weighs_the_outputs_against_each_other():
    together = run([0.1] * (N + 1), [0.1] * (N + 1))
    apart = run([0.1] * (N + 1), [-0.1] * (N + 1))
    labeller = taste("relative_motion")
    # y / s_y = (0.5, +-0.5) for t = 1..6: (y1 - y2)^2 + 0.1 (y1^2 + y2^2) per step
    assert labeller.score(together) == pytest.approx(N * 0.1 * 0.5)
    assert labeller.score(apart) == pytest.approx(N * (1.0 + 0.1 * 0.5))
    assert labeller.compare(together, apart) == 1.0
    assert labeller.describe()["held_out"] is True


def test_no_overshoot_always_loses_to_a_run_that_does_not_overshoot():
    over = run([0.1, -0.07, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * (N + 1))  # past 0 by 0.07 > eps
    slow = run(NEVER, [0.0] * (N + 1))
    labeller = taste("no_overshoot")
    assert labeller.score(over) == 2.0 + N + 1
    assert labeller.score(slow) == float(N)
    assert labeller.compare(over, slow) == 0.0
    # an output that starts inside the band overshoots when it leaves it
    leaves = run(SETTLE_2, [0.0, 0.06, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert labeller.score(leaves) == 2.0 + N + 1
    # whatever the person's temperature, only a flip reverses the class
    hot = taste("no_overshoot", temperature=1e6)
    assert [hot.compare(slow, over) for _ in range(200)] == [1.0] * 200
    # within a class the settling time decides, then the smaller overshoot
    small = run([0.1, -0.06, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * (N + 1))
    assert labeller.compare(small, over) == 1.0
    assert taste("no_overshoot", bound=0.1).score(over) == 2.0


def test_input_peak_always_loses_past_half_the_input_range():
    strong = run(SETTLE_2, [0.0] * (N + 1), u=[1.5, 0, 0, 0, 0, 0])
    weak = run(SETTLE_4, [0.0] * (N + 1), u=[1.0, 0, 0, 0, 0, 0])
    labeller = taste("input_peak")
    assert (labeller.score(strong), labeller.score(weak)) == (2.0 + N + 1, 4.0)
    assert labeller.compare(strong, weak) == 0.0
    assert taste("input_peak", fraction=0.8).compare(strong, weak) == 1.0


def test_smooth_input_sums_squared_input_steps_and_output_energy():
    still = [0.0] * (N + 1)
    steady = run(still, still, u=[1.0] * N)  # one step of 1/2 (scaled), then none
    jumpy = run(still, still, u=[1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    labeller = taste("smooth_input")
    assert labeller.score(steady) == pytest.approx(0.25)
    assert labeller.score(jumpy) == pytest.approx(0.25 + 5 * 1.0)
    late = run([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2], still)
    assert taste("smooth_input", output_weight=2.0).score(late) == pytest.approx(2.0)


def test_itae_weighs_late_errors_by_their_time():
    early = run([0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * (N + 1))
    late = run([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2], [0.0] * (N + 1))
    labeller = taste("itae")
    assert (labeller.score(early), labeller.score(late)) == (1.0, 6.0)
    assert labeller.compare(early, late) == 1.0


def test_deadline_meets_first_then_least_energy():
    # N // 3 = 2: settling by step 2 meets the deadline
    met_costly = run(SETTLE_2, [0.0] * (N + 1), u=[2.0, 2.0, 0, 0, 0, 0])  # E = 2
    met_cheap = run(SETTLE_2, [0.0] * (N + 1), u=[2.0, 0, 0, 0, 0, 0])  # E = 1
    missed_cheap = run(SETTLE_4, [0.0] * (N + 1))  # E = 0
    missed_never = run(NEVER, [0.0] * (N + 1))
    labeller = taste("deadline")
    scores = [labeller.score(r) for r in (met_costly, met_cheap, missed_cheap, missed_never)]
    assert scores == pytest.approx([2 / 3, 1 / 2, 5.0, 7.0])
    assert labeller.compare(met_cheap, met_costly) == 1.0
    assert labeller.compare(missed_cheap, met_costly) == 0.0
    assert labeller.compare(missed_cheap, missed_never) == 1.0
    # the differences in JNDs: 10% energy steps between two that met, steps between two that
    # missed, infinite across the deadline
    d = labeller.difference(np.array(scores[:3]), np.array([scores[1], scores[0], scores[3]]))
    np.testing.assert_allclose(d[:2], [np.log(0.5) / np.log(1.1), np.log(2) / np.log(1.1)])
    assert d[2] == 2.0
    assert labeller.difference(np.array([0.5]), np.array([5.0]))[0] == np.inf
    with pytest.raises(ValueError, match="deadline must be a step"):
        taste("deadline", deadline=N)


def test_every_taste_refuses_an_option_it_does_not_take():
    with pytest.raises(ValueError, match=r"'itae': unknown option\(s\) \['output'\]"):
        taste("itae", output=1)


@pytest.mark.parametrize(
    ("name", "option", "value"),
    [
        ("no_overshoot", "bound", "big"),
        ("no_overshoot", "bound", -1.0),
        ("input_peak", "fraction", 0.0),
        ("smooth_input", "output_weight", float("nan")),
        ("input_heavy", "input_weight", True),
    ],
)
def test_a_bad_option_value_names_the_taste_and_the_option(name, option, value):
    with pytest.raises(ValueError, match=f"labeller '{name}': {option} must be a number"):
        taste(name, **{option: value})
