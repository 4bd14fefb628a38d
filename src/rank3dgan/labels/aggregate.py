"""From answers to training pairs: a Bradley–Terry model that weighs each labeller by how
reliable they are.

The scores come from choix (``ilsr_pairwise_dense``: the maximum-likelihood Bradley–Terry
strengths by iterative Luce spectral ranking, with its ``alpha`` regularisation so that a
sparse or contradictory set of answers still has a finite, unique solution). choix is small
(numpy and scipy only), maintained, and fits weighted comparison counts, which is what the
labeller weights below need; crowd-kit's noisy Bradley–Terry would bring pandas, nltk and
transformers with it.

The model:

* "left" / "right" is a win for that mesh, "about the same" half a win each way, "can't tell"
  carries nothing;
* each labeller's answers count with a weight ``log(rho / (1 - rho))``, the log-odds of their
  reliability rho (the weight of a voter of known accuracy in a majority vote), so that a
  labeller who answers at random counts for nothing; rho is the maximum a posteriori
  probability that their answer is right, given the Bradley–Terry fit *without them* (so a
  labeller cannot vouch for themselves): an answer the others' fit finds certain counts fully
  for or against them, one it cannot decide counts little. A Beta(4, 1) prior keeps a
  labeller with few answers near 0.8;
* a few rounds alternate the fit and the weights.

A pair's training label is the order of its two meshes' fitted strengths, which folds in every
other answer (so a flipped answer that contradicts a chain of others is outvoted); a pair that
its labellers called "about the same" more than decisively stays unordered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rank3dgan.labels.answers import Answers

PRIOR_AGREE, PRIOR_DISAGREE = 4.0, 1.0
"""Beta prior on a labeller's reliability, as pseudo-counts of agreeing / disagreeing answers."""


@dataclass(frozen=True)
class Aggregate:
    """Combined answers: one row per compared unordered pair."""

    i: np.ndarray
    """(Q,) int64, the lower mesh index of each pair."""
    j: np.ndarray
    """(Q,) int64, the higher."""
    label: np.ndarray
    """(Q,) int8: 1 = mesh i has more, 0 = i has less, -1 = no order (about the same)."""
    answers: np.ndarray
    """(Q,) int64, how many answers the pair got (can't-tell ones included)."""
    strength: dict[int, float]
    """Mesh index -> fitted Bradley–Terry log-strength (meshes that were compared)."""
    reliability: dict[str, float]
    """Labeller -> estimated probability that their decisive answer is right."""
    unsure: int
    """Answers "can't tell" (they carry no order)."""


def _counts(items: np.ndarray, win: np.ndarray, lose: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(M, M) weighted win counts, comp[a, b] = weight of a beating b."""
    comp = np.zeros((len(items), len(items)))
    np.add.at(comp, (win, lose), weight)
    return comp


def _strengths(comp: np.ndarray, alpha: float) -> np.ndarray:
    import choix

    if not comp.any():
        return np.zeros(len(comp))
    return np.asarray(choix.ilsr_pairwise_dense(comp, alpha=alpha, max_iter=500, tol=1e-8))


def aggregate_answers(answers: Answers, alpha: float = 0.01, rounds: int = 4) -> Aggregate:
    """Combine noisy answers of several labellers.

    Args:
        answers: the live answers (`read_answers`).
        alpha: choix's regularisation (a pseudo-comparison rate between every two meshes).
        rounds: fit / reweight rounds.

    Returns:
        The combined pairs, strengths and labeller reliabilities.
    """
    left, right = answers.left, answers.right
    items, inverse = np.unique(np.r_[left, right], return_inverse=True)
    a, b = inverse[: len(left)], inverse[len(left) :]
    kind = np.array(answers.answer)
    who = np.array(answers.labeller)
    labellers = sorted(set(answers.labeller))
    decisive = (kind == "left") | (kind == "right")
    same = kind == "same"
    win = np.where(kind == "left", a, b)
    lose = np.where(kind == "left", b, a)
    # "about the same": half a win each way
    rows_w = np.r_[win[decisive], a[same], b[same]]
    rows_l = np.r_[lose[decisive], b[same], a[same]]
    rows_who = np.r_[who[decisive], who[same], who[same]]
    rows_share = np.r_[np.ones(decisive.sum()), np.full(2 * same.sum(), 0.5)]

    reliability = {name: PRIOR_AGREE / (PRIOR_AGREE + PRIOR_DISAGREE) for name in labellers}
    for _ in range(rounds if len(labellers) > 1 else 0):
        updated = {}
        for name in labellers:
            others = rows_who != name
            weight = rows_share[others] * _weights(reliability, rows_who[others])
            theta = _strengths(_counts(items, rows_w[others], rows_l[others], weight), alpha)
            mine = decisive & (who == name)
            updated[name] = _reliability(theta[win[mine]] - theta[lose[mine]])
        reliability = updated
    weight = rows_share * _weights(reliability, rows_who)
    theta = _strengths(_counts(items, rows_w, rows_l, weight), alpha)

    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keys, pair_of = np.unique(lo * len(items) + hi, return_inverse=True)
    qi, qj = keys // len(items), keys % len(items)
    voter = np.array([_log_odds(reliability[w]) for w in who])
    tie_weight = np.bincount(pair_of, voter * same, len(keys))
    order_weight = np.bincount(pair_of, voter * decisive, len(keys))
    label = np.where(theta[qi] > theta[qj], 1, 0).astype(np.int8)
    label[(tie_weight > order_weight) | (tie_weight + order_weight == 0)] = -1
    return Aggregate(
        i=items[qi].astype(np.int64),
        j=items[qj].astype(np.int64),
        label=label,
        answers=np.bincount(pair_of, minlength=len(keys)).astype(np.int64),
        strength={int(m): float(t) for m, t in zip(items, theta, strict=True)},
        reliability=reliability,
        unsure=int((kind == "unsure").sum()),
    )


RHO_GRID = np.linspace(0.5, 0.999, 500)


def _reliability(gap: np.ndarray) -> float:
    """MAP reliability rho of a labeller from the others' strength gaps of their answers.

    Under the others' fit, the labeller's answer is right with probability p = sigmoid(gap);
    they give it with probability rho p + (1 - rho)(1 - p). The Beta prior's log density is
    added, and rho is maximised over [0.5, 1) on a grid.

    Args:
        gap: (D,) winner's minus loser's strength, one per decisive answer of the labeller.
    """
    p = 1.0 / (1.0 + np.exp(-gap))[:, None]  # (D, 1)
    rho = RHO_GRID[None, :]
    loglik = np.log(rho * p + (1 - rho) * (1 - p)).sum(axis=0)
    loglik += (PRIOR_AGREE - 1) * np.log(RHO_GRID) + (PRIOR_DISAGREE - 1) * np.log(1 - RHO_GRID)
    return float(RHO_GRID[int(np.argmax(loglik))])


def _weights(reliability: dict[str, float], who: np.ndarray) -> np.ndarray:
    """(R,) log-odds weights of the answers' labellers, scaled to mean 1 (so that the
    strengths keep the scale of one answer per comparison)."""
    w = np.array([_log_odds(reliability[name]) for name in who])
    return w / w.mean() if len(w) and w.mean() > 0 else w


def _log_odds(rho: float) -> float:
    rho = min(max(rho, 1e-6), 1 - 1e-6)
    return max(float(np.log(rho / (1 - rho))), 0.0)
