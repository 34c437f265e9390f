"""The learner's label-only measures of what the labels bought (`prefmpc_learner.loop.progress`)."""

from __future__ import annotations

import pytest

from prefmpc_learner.loop.progress import AgreementCurve, agreement, favoured


@pytest.mark.parametrize(
    ("probability", "label", "score"),
    [(0.9, 1.0, 1.0), (0.9, 0.0, 0.0), (0.2, 0.0, 1.0), (0.2, 1.0, 0.0), (0.7, 0.5, 0.5),
     (0.5, 1.0, 0.5)],
)  # fmt: skip
def test_agreement_is_whether_the_predicted_side_was_the_answer(probability, label, score):
    assert agreement(probability, label) == score


def test_the_curve_is_cumulative_by_round_and_drops_a_withdrawn_answer():
    curve = AgreementCurve()
    curve.add("d0", 0, None, 1.0)  # D^0: no fit predicted it
    curve.add("q1", 1, 0.8, 1.0)
    curve.add("q2", 2, 0.8, 0.0)
    curve.add("q3", 3, 0.3, 0.0)
    assert curve.points(3) == ([1, 2, 3], [1.0, 0.5, 2 / 3], [1, 2, 3])
    curve.withdraw("q2")
    curve.add("q2/r1", 3, 0.6, 1.0)  # asked again in round 3
    assert curve.points(3) == ([1, 2, 3], [1.0, 1.0, 1.0], [1, 1, 3])
    assert curve.points(0) == ([], [], [])


def test_the_favoured_member_wins_the_largest_share_of_its_pairs():
    pairs = [(("c0", "x0"), ("c1", "x0")), (("c2", "x1"), ("c0", "x1")),
             (("c1", "x2"), ("c2", "x2")), (("c1", "x3"), ("qs/k1/fit", "x3"))]  # fmt: skip
    assert favoured(pairs, {}, ["c0", "c1", "c2"]) is None
    # c0 beats c1, loses to c2 (1/2); c2 wins 1 of 2; c1 wins against c2 only (1/2)
    labels = {0: 1.0, 1: 1.0, 2: 1.0, 3: 1.0}  # pair 3: a learned theta, not counted
    assert favoured(pairs, labels, ["c0", "c1", "c2"]) == "c0"  # all 1/2, c0 first
    assert favoured(pairs, {**labels, 2: 0.0}, ["c0", "c1", "c2"]) == "c2"  # 2 of 2
    assert favoured(pairs, {0: 0.5}, ["c0", "c1", "c2"]) == "c0"  # a tie: half each
