"""Pairwise comparisons: sampling from opposite ends or over the range, holdout split, noise.

Labels follow the paper's multi-attribute ranking loss (eq. m-rank): per pair and attribute,
1 = mesh i has more, 0 = i has less, −1 = not compared. By default pairs are drawn from opposite
ends of every ranked attribute where the data allow it (the paper's appendix samples all ranked
components at once), otherwise from opposite ends of one attribute. A small held-out split may
allow fewer pairs than asked: it gets every pair it allows, and a `DatasetWarning` says so.
With a minimum gap (`sample_range_pairs`, ``prepare --pair-gap``) pairs come from the whole
range instead, the two meshes at least that far apart in the attribute's quantiles, so a ranker
learns the order within the range and not only between its ends.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from rank3dgan.data.errors import DatasetWarning, SourceError

TRAIN, HOLDOUT = 0, 1


@dataclass(frozen=True)
class Pairs:
    """P comparisons between the meshes of a dataset."""

    i: np.ndarray
    """(P,) int64 index of the first mesh."""
    j: np.ndarray
    """(P,) int64 index of the second mesh."""
    labels: np.ndarray
    """(P, A) int8: 1 = i has more, 0 = i has less, −1 = not compared."""
    split: np.ndarray
    """(P,) uint8: 0 = train, 1 = holdout."""
    flipped: np.ndarray
    """(P, A) bool: label flipped by label noise (never on holdout pairs)."""

    def __len__(self) -> int:
        return len(self.i)


def split_meshes(n: int, holdout: float, rng: np.random.Generator) -> np.ndarray:
    """Random holdout split of N meshes.

    Returns:
        (N,) uint8, 1 for the round(holdout * N) held-out meshes.
    """
    if not 0.0 <= holdout < 1.0:
        raise SourceError(f"holdout must be in [0, 1), got {holdout}")
    split = np.zeros(n, dtype=np.uint8)
    split[rng.permutation(n)[: int(round(holdout * n))]] = HOLDOUT
    return split


def label_pairs(
    attributes: np.ndarray, i: np.ndarray, j: np.ndarray, compared: np.ndarray
) -> np.ndarray:
    """Ground-truth labels.

    Args:
        attributes: (N, A) ground-truth values.
        i, j: (P,) mesh indices.
        compared: (P, A) bool, which attributes each pair compares.

    Returns:
        (P, A) int8: 1 where a_i > a_j, 0 where a_i < a_j, −1 where not compared or tied.
    """
    ai, aj = attributes[i], attributes[j]
    labels = np.where(ai > aj, 1, 0).astype(np.int8)
    labels[~compared | (ai == aj) | ~np.isfinite(ai - aj)] = -1
    return labels


def _two_ended(ends: np.ndarray) -> np.ndarray:
    """(M, A) int8 ends -> (A,) bool: which attributes have meshes at both ends."""
    return (ends > 0).any(axis=0) & (ends < 0).any(axis=0)


def _end_codes(ends: np.ndarray) -> np.ndarray:
    """(M, A) int8 ends -> (M,) int64 end pattern, bit a set where attribute a is at the top."""
    return ((ends > 0).astype(np.int64) << np.arange(ends.shape[1])).sum(axis=1)


def _drawable_codes(ends: np.ndarray) -> list[tuple[int, int]]:
    """The pairs of end patterns (a < b) that `sample_pairs` can draw a pair from.

    Mesh i's partner is at the opposite end of every attribute when some mesh is (pattern
    ``~a``), else at the opposite end of one attribute (any other pattern); a pair of
    patterns is drawable from either side.
    """
    full = (1 << ends.shape[1]) - 1
    present = {int(c) for c in np.unique(_end_codes(ends))}
    return [
        (a, b)
        for a in sorted(present)
        for b in sorted(present)
        if a < b and (b == full ^ a or full ^ a not in present or full ^ b not in present)
    ]


def count_drawable_pairs(ends: np.ndarray) -> int:
    """How many distinct unordered pairs `sample_pairs` can draw among meshes with these ends.

    Args:
        ends: (M, A) int8 ends (+1 / −1) of the candidate meshes.
    """
    sizes = dict(zip(*np.unique(_end_codes(ends), return_counts=True), strict=True))
    return int(sum(int(sizes[a]) * int(sizes[b]) for a, b in _drawable_codes(ends)))


def sample_pairs(
    ends: np.ndarray,
    attributes: np.ndarray,
    candidates: np.ndarray,
    n_pairs: int,
    rng: np.random.Generator,
    max_tries: int = 50,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw comparisons among some meshes.

    For each pair, mesh i is uniform among the candidates and j is drawn among the candidates
    at the opposite end of every attribute; if there is none, among those at the opposite end of
    one random attribute that has both ends among the candidates. Order is random (i is the
    "more" mesh about half the time). Unordered pairs are distinct unless the candidates cannot
    give enough (`count_drawable_pairs`).

    Args:
        ends: (N, A) int8 ends (+1 / −1) of the ranked attributes.
        attributes: (N, A) ground-truth values that set the labels.
        candidates: (M,) mesh indices to draw from.
        n_pairs: P.

    Returns:
        i (P,), j (P,) int64 and labels (P, A) int8.

    Raises:
        SourceError: P > 0 and no attribute has both ends among the candidates.
    """
    if n_pairs == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, ends.shape[1]), np.int8)
    e = ends[candidates]
    n_attr = ends.shape[1]
    covered = np.flatnonzero(_two_ended(e))
    if len(covered) == 0:
        raise SourceError(
            f"cannot draw pairs: the meshes ({len(candidates)}) do not cover both ends of any "
            "attribute; use more meshes (--meshes)"
        )
    code = _end_codes(e)  # (M,) end pattern
    full = (1 << n_attr) - 1
    by_code = {int(c): candidates[code == c] for c in np.unique(code)}
    by_end = {(a, s): candidates[e[:, a] == s] for a in covered for s in (-1, 1)}
    seen: set[tuple[int, int]] = set()
    out_i = np.empty(n_pairs, np.int64)
    out_j = np.empty(n_pairs, np.int64)
    for p in range(n_pairs):
        for _ in range(max_tries):
            k = int(rng.integers(len(candidates)))
            i = int(candidates[k])
            pool = by_code.get(full ^ int(code[k]))
            if pool is None:
                a = int(covered[rng.integers(len(covered))])
                pool = by_end[(a, -int(e[k, a]))]
            j = int(pool[rng.integers(len(pool))])
            key = (min(i, j), max(i, j))
            if key not in seen:
                break
        seen.add(key)
        out_i[p], out_j[p] = i, j
    compared = ends[out_i] == -ends[out_j]
    return out_i, out_j, label_pairs(attributes, out_i, out_j, compared)


def sample_range_pairs(
    attributes: np.ndarray,
    candidates: np.ndarray,
    n_pairs: int,
    min_gap: float,
    rng: np.random.Generator,
    max_tries: int = 50,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw comparisons over the whole range, the meshes at least ``min_gap`` apart in quantile.

    Quantiles are the candidates' ranks on each attribute, scaled to [0, 1]. For each pair an
    attribute a is chosen uniformly, mesh i uniformly among the candidates, and j uniformly
    among those at least ``min_gap`` from i in a's quantiles; the pair compares every attribute
    on which the two are that far apart (so always a). Order is random; unordered pairs are
    distinct unless ``max_tries`` draws find no new one.

    Args:
        attributes: (N, A) ground-truth values that set the labels (finite on the candidates).
        candidates: (M,) mesh indices to draw from, M >= 2.
        n_pairs: P.
        min_gap: in (0, 0.5], so that every mesh has a partner.

    Returns:
        i (P,), j (P,) int64 and labels (P, A) int8.

    Raises:
        SourceError: a bad gap, fewer than 2 candidates, or a non-finite attribute value.
    """
    n_attr = attributes.shape[1]
    if n_pairs == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, n_attr), np.int8)
    if not 0.0 < min_gap <= 0.5:
        raise SourceError(f"the pairs' minimum quantile gap must be in (0, 0.5], got {min_gap}")
    m = len(candidates)
    values = attributes[candidates]
    if m < 2 or not np.isfinite(values).all():
        raise SourceError(
            f"cannot draw pairs over the range: it needs at least 2 meshes ({m}) with a known "
            "value of every ranked attribute"
        )
    order = np.argsort(values, axis=0, kind="stable")  # (M, A): candidate positions by value
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(m)[:, None].repeat(n_attr, 1), axis=0)
    quantile = rank / (m - 1)  # (M, A)
    gap = int(np.ceil(min_gap * (m - 1) - 1e-9))  # rank distance of min_gap
    seen: set[tuple[int, int]] = set()
    out = np.empty((n_pairs, 2), np.int64)  # positions among the candidates
    for p in range(n_pairs):
        for _ in range(max_tries):
            a = int(rng.integers(n_attr))
            k = int(rng.integers(m))
            below = max(0, rank[k, a] - gap + 1)  # ranks 0 .. rank - gap
            above = max(0, m - (rank[k, a] + gap))  # ranks rank + gap .. m - 1
            t = int(rng.integers(below + above))
            partner = int(order[t if t < below else rank[k, a] + gap + (t - below), a])
            key = (min(k, partner), max(k, partner))
            if key not in seen:
                break
        seen.add(key)
        out[p] = (k, partner) if rng.random() < 0.5 else (partner, k)
    compared = np.abs(quantile[out[:, 0]] - quantile[out[:, 1]]) >= min_gap - 1e-9
    i, j = candidates[out[:, 0]].astype(np.int64), candidates[out[:, 1]].astype(np.int64)
    return i, j, label_pairs(attributes, i, j, compared)


def all_drawable_pairs(
    ends: np.ndarray, attributes: np.ndarray, candidates: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every distinct pair `sample_pairs` could draw among the candidates, in random order.

    Args:
        ends: (N, A) int8 ends.
        attributes: (N, A) ground truth.
        candidates: (M,) mesh indices.

    Returns:
        i (P,), j (P,) int64 and labels (P, A) int8, P = `count_drawable_pairs`.
    """
    e = ends[candidates]
    code = _end_codes(e)
    if count_drawable_pairs(e) == 0:  # (and no random draws, so the caller's stream is unchanged)
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, ends.shape[1]), np.int8)
    parts = [
        np.stack(np.meshgrid(candidates[code == a], candidates[code == b]), -1).reshape(-1, 2)
        for a, b in _drawable_codes(e)
    ]
    ij = np.concatenate(parts)  # (P, 2)
    ij = ij[rng.permutation(len(ij))]
    swap = rng.random(len(ij)) < 0.5  # i is the "more" mesh about half the time
    ij[swap] = ij[swap, ::-1]
    i, j = ij[:, 0].astype(np.int64), ij[:, 1].astype(np.int64)
    return i, j, label_pairs(attributes, i, j, ends[i] == -ends[j])


def add_label_noise(
    labels: np.ndarray, rows: np.ndarray, fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Flip exactly round(fraction * C) of the C compared labels in the given rows.

    Args:
        labels: (P, A) int8.
        rows: (P,) bool, the pairs that may be corrupted (the training pairs).
        fraction: in [0, 1].

    Returns:
        The noisy labels (P, A) int8 and the flip mask (P, A) bool.
    """
    if not 0.0 <= fraction <= 1.0:
        raise SourceError(f"label noise must be in [0, 1], got {fraction}")
    eligible = np.flatnonzero(((labels >= 0) & rows[:, None]).ravel())
    flip = np.zeros(labels.size, dtype=bool)
    flip[rng.choice(eligible, int(round(fraction * len(eligible))), replace=False)] = True
    flip = flip.reshape(labels.shape)
    noisy = labels.copy()
    noisy[flip] = 1 - noisy[flip]
    return noisy, flip


def make_pairs(
    ends: np.ndarray,
    attributes: np.ndarray,
    mesh_split: np.ndarray,
    n_pairs: int,
    holdout: float,
    label_noise: float,
    rng: np.random.Generator,
    min_gap: float | None = None,
) -> Pairs:
    """Training and held-out comparisons: each among its own split of the meshes.

    Args:
        ends: (N, A) int8 ends.
        attributes: (N, A) ground truth.
        mesh_split: (N,) uint8 from `split_meshes`.
        n_pairs: P in all; round(holdout * P) of them held out.
        label_noise: fraction of the training labels flipped.
        min_gap: None draws from opposite ends (`sample_pairs`); a quantile gap draws over the
            whole range (`sample_range_pairs`), in both splits.

    Returns:
        The pairs, training pairs first.
    """
    n_hold = int(round(holdout * n_pairs))
    n_train = n_pairs - n_hold
    train, hold = np.flatnonzero(mesh_split == TRAIN), np.flatnonzero(mesh_split == HOLDOUT)
    if min_gap is not None:
        parts = [
            sample_range_pairs(attributes, meshes, count, min_gap, rng)
            for meshes, count in ((train, n_train), (hold, n_hold))
        ]
        i, j, labels = (np.concatenate(x) for x in zip(*parts, strict=True))
        split = np.repeat(np.array([TRAIN, HOLDOUT], np.uint8), [n_train, n_hold])
        labels, flipped = add_label_noise(labels, split == TRAIN, label_noise, rng)
        return Pairs(i, j, labels, split, flipped)
    if n_train > 0 and not _two_ended(ends[train]).all():
        raise SourceError(
            f"cannot draw pairs: the training meshes ({len(train)}) do not cover both ends of "
            "every attribute; use more meshes (--meshes)"
        )
    trained = sample_pairs(ends, attributes, train, n_train, rng)
    available = count_drawable_pairs(ends[hold])
    if n_hold < available:
        held = sample_pairs(ends, attributes, hold, n_hold, rng)
    else:  # the held-out meshes allow no more pairs than asked: take every one
        held = all_drawable_pairs(ends, attributes, hold, rng)
    if n_hold > available:
        if n_train == 0 and available == 0:
            raise SourceError(
                f"cannot draw any of the {n_pairs} pairs asked: the held-out meshes ({len(hold)}) "
                "do not cover both ends of any attribute; use more meshes (--meshes) or more "
                "pairs (--pairs)"
            )
        warnings.warn(
            f"the held-out meshes ({len(hold)}) allow {available} of the {n_hold} held-out "
            f"pairs asked, so the dataset has {available} (more meshes, --meshes, give more)",
            DatasetWarning,
            stacklevel=2,
        )
    i, j, labels = (np.concatenate(x) for x in zip(trained, held, strict=True))
    split = np.repeat(np.array([TRAIN, HOLDOUT], np.uint8), [len(trained[0]), len(held[0])])
    labels, flipped = add_label_noise(labels, split == TRAIN, label_noise, rng)
    return Pairs(i, j, labels, split, flipped)


def split_given_pairs(
    i: np.ndarray,
    j: np.ndarray,
    labels: np.ndarray,
    mesh_split: np.ndarray,
    label_noise: float,
    rng: np.random.Generator,
) -> tuple[Pairs, int]:
    """Split fixed comparisons (e.g. from a CSV) by the split of their meshes.

    A pair between a training and a held-out mesh would leak the held-out mesh into training,
    so it is dropped.

    Returns:
        The kept pairs (training first) and the number dropped.
    """
    si, sj = mesh_split[i], mesh_split[j]
    order = np.concatenate([np.flatnonzero((si == s) & (sj == s)) for s in (TRAIN, HOLDOUT)])
    split = mesh_split[i[order]].astype(np.uint8)
    noisy, flipped = add_label_noise(labels[order], split == TRAIN, label_noise, rng)
    return Pairs(i[order], j[order], noisy, split, flipped), int(len(i) - len(order))
