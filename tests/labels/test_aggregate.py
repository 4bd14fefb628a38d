"""The aggregation recovers a planted order from noisy answers of labellers of known
reliability, weighs each labeller by how often they are right, and keeps ties unordered."""

from __future__ import annotations

import numpy as np

from rank3dgan.labels.aggregate import aggregate_answers
from rank3dgan.labels.answers import Answers
from rank3dgan.labels.scorer import spearman


def planted_answers(
    truth: np.ndarray, accuracy: dict[str, float], per_labeller: int, seed: int = 0
) -> Answers:
    """Each labeller answers random pairs, right with its own probability."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, acc in accuracy.items():
        for _ in range(per_labeller):
            a, b = rng.choice(len(truth), 2, replace=False)
            right_answer = "left" if truth[a] > truth[b] else "right"
            wrong = "right" if right_answer == "left" else "left"
            rows.append((name, a, b, right_answer if rng.random() < acc else wrong))
    order = rng.permutation(len(rows))
    rows = [rows[k] for k in order]
    return Answers(
        seq=np.arange(1, len(rows) + 1),
        row=np.arange(2, len(rows) + 2),
        labeller=tuple(r[0] for r in rows),
        left=np.array([r[1] for r in rows], np.int64),
        right=np.array([r[2] for r in rows], np.int64),
        answer=tuple(r[3] for r in rows),
        attribute=("",) * len(rows),
    )


def test_planted_order_is_recovered_and_reliabilities_ranked():
    truth = np.random.default_rng(1).permutation(60).astype(float)
    accuracy = {"careful": 0.95, "good": 0.85, "noisy": 0.7, "random-a": 0.5, "random-b": 0.5}
    answers = planted_answers(truth, accuracy, per_labeller=300)
    agg = aggregate_answers(answers)
    strength = np.array([agg.strength[m] for m in range(60)])
    assert spearman(strength, truth) > 0.93
    rel = agg.reliability
    assert rel["careful"] > rel["good"] > rel["noisy"] > max(rel["random-a"], rel["random-b"])
    assert rel["careful"] > 0.9 and max(rel["random-a"], rel["random-b"]) < 0.62
    # Training labels follow the planted order far more often than the raw answers do.
    correct = (truth[agg.i] > truth[agg.j]) == (agg.label == 1)
    raw_right = np.mean(
        [
            (truth[a] > truth[b]) == (ans == "left")
            for a, b, ans in zip(answers.left, answers.right, answers.answer, strict=True)
        ]
    )
    assert correct.mean() > 0.9 > raw_right


def test_weighting_beats_counting_every_labeller_alike():
    truth = np.random.default_rng(2).permutation(40).astype(float)
    accuracy = {"expert": 0.95, **{f"spam{k}": 0.5 for k in range(4)}}
    answers = planted_answers(truth, accuracy, per_labeller=150, seed=3)
    agg = aggregate_answers(answers)
    flat = aggregate_answers(answers, rounds=0)
    rho = spearman(np.array([agg.strength[m] for m in range(40)]), truth)
    rho_flat = spearman(np.array([flat.strength[m] for m in range(40)]), truth)
    assert rho > rho_flat + 0.1 and rho > 0.85


def test_same_answers_leave_a_pair_unordered_and_unsure_carries_nothing():
    answers = Answers(
        seq=np.arange(1, 6),
        row=np.arange(2, 7),
        labeller=("a",) * 5,
        left=np.array([0, 0, 2, 3, 1]),
        right=np.array([1, 1, 3, 4, 2]),
        answer=("same", "same", "left", "unsure", "right"),
        attribute=("",) * 5,
    )
    agg = aggregate_answers(answers)
    pairs = {(int(i), int(j)): int(lab) for i, j, lab in zip(agg.i, agg.j, agg.label, strict=True)}
    assert pairs[(0, 1)] == -1  # twice "about the same"
    assert pairs[(3, 4)] == -1  # only "can't tell"
    assert pairs[(2, 3)] == 1 and pairs[(1, 2)] == 0
    assert agg.unsure == 1 and dict(zip(zip(agg.i, agg.j), agg.answers))[(0, 1)] == 2
