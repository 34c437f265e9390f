"""What the labels have bought, by the learner's own label-only measures (never an oracle
quantity): how often it predicted an answer before it asked, and which C^0 member the answers
favour. The labelling page draws both (`/learner/progress`)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from prefmpc_learner.loop.problem import TrajKey

__all__ = ["AGREEMENT", "FAVOURED", "AgreementCurve", "agreement", "favoured"]

AGREEMENT = (
    "agreement",
    "the share of your answers, after the learner's first fit, that it predicted before it "
    "asked (its fit then said which side you would prefer; a tie, or an even prediction, "
    "counts half)",
)
"""Name and caption of the measure `AgreementCurve` draws."""
FAVOURED = (
    "Best of C^0: the member of the initial controllers that won the largest share of its "
    "pairs in your answers (ties count half)."
)
"""How `favoured` picks the reference beside the published controller."""


def agreement(probability: float, label: float) -> float:
    """1 when the side the learner predicted (first if ``probability`` > 1/2) is the answer
    ``label`` (1 first, 0 second), 0 when it is the other, 1/2 for a tie or an even guess."""
    if label == 0.5 or probability == 0.5:
        return 0.5
    return float((probability > 0.5) == (label > 0.5))


@dataclass
class AgreementCurve:
    """The agreement of the answers given in label rounds 1..k, for every k: answer i of round
    k was predicted by the fit of iteration k - 1 before it was asked. A withdrawn answer leaves
    the curve; its pair's new answer counts in the round it was given."""

    scores: dict[str, tuple[int, float]] = field(default_factory=dict)

    def add(self, query_id: str, round_k: int, probability: float | None, label: float) -> None:
        """The answer to ``query_id`` given in round ``round_k`` (nothing before a first fit:
        ``probability`` None)."""
        if probability is not None and round_k >= 1:
            self.scores[query_id] = (round_k, agreement(probability, label))

    def withdraw(self, query_id: str) -> None:
        self.scores.pop(query_id, None)

    def points(self, last: int) -> tuple[list[int], list[float], list[int]]:
        """(iterations k, cumulative agreement of rounds 1..k, answers it rests on) for
        k = 1..``last`` where at least one answer counts."""
        ks, values, counts = [], [], []
        for k in range(1, last + 1):
            within = [score for round_k, score in self.scores.values() if round_k <= k]
            if within:
                ks.append(k)
                values.append(sum(within) / len(within))
                counts.append(len(within))
        return ks, values, counts


def favoured(
    pairs: Sequence[tuple[TrajKey, TrajKey]], labels: Mapping[int, float], members: Iterable[str]
) -> str | None:
    """The member of ``members`` (C^0's controller ids) with the largest share of wins in the
    labelled ``pairs`` where it met another member (a tie counts half; a tie of shares goes to
    the member with more such pairs, then to the earlier one); None before any such label."""
    order = {cid: i for i, cid in enumerate(members)}
    won: dict[str, float] = {}
    met: dict[str, int] = {}
    for pair_id, label in labels.items():
        (a, _), (b, _) = pairs[pair_id]
        if a not in order or b not in order:
            continue
        for cid, share in ((a, label), (b, 1.0 - label)):
            won[cid] = won.get(cid, 0.0) + share
            met[cid] = met.get(cid, 0) + 1
    if not met:
        return None
    return min(met, key=lambda cid: (-won[cid] / met[cid], -met[cid], order[cid]))
