"""Pairwise comparisons: sampling from opposite ends, holdout split, label noise.

Labels follow the paper's multi-attribute ranking loss (eq. m-rank): per pair and attribute,
1 = mesh i has more, 0 = i has less, −1 = not compared. Pairs are drawn from opposite ends of
every ranked attribute where the data allow it (the paper's appendix samples all ranked
components at once), otherwise from opposite ends of one attribute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rank3dgan.data.errors import SourceError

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
    one random attribute. Order is random (i is the "more" mesh about half the time). Unordered
    pairs are distinct unless the candidates cannot give enough.

    Args:
        ends: (N, A) int8 ends (+1 / −1) of the ranked attributes.
        attributes: (N, A) ground-truth values that set the labels.
        candidates: (M,) mesh indices to draw from.
        n_pairs: P.

    Returns:
        i (P,), j (P,) int64 and labels (P, A) int8.
    """
    if n_pairs == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, ends.shape[1]), np.int8)
    e = ends[candidates]
    n_attr = ends.shape[1]
    if not all((e[:, a] > 0).any() and (e[:, a] < 0).any() for a in range(n_attr)):
        raise SourceError(
            f"cannot draw pairs: {len(candidates)} meshes do not cover both ends of every "
            "attribute; use more meshes"
        )
    code = ((e > 0).astype(np.int64) << np.arange(n_attr)).sum(axis=1)  # (M,) end pattern
    full = (1 << n_attr) - 1
    by_code = {int(c): candidates[code == c] for c in np.unique(code)}
    by_end = {(a, s): candidates[e[:, a] == s] for a in range(n_attr) for s in (-1, 1)}
    seen: set[tuple[int, int]] = set()
    out_i = np.empty(n_pairs, np.int64)
    out_j = np.empty(n_pairs, np.int64)
    for p in range(n_pairs):
        for _ in range(max_tries):
            k = int(rng.integers(len(candidates)))
            i = int(candidates[k])
            pool = by_code.get(full ^ int(code[k]))
            if pool is None:
                a = int(rng.integers(n_attr))
                pool = by_end[(a, -int(e[k, a]))]
            j = int(pool[rng.integers(len(pool))])
            key = (min(i, j), max(i, j))
            if key not in seen:
                break
        seen.add(key)
        out_i[p], out_j[p] = i, j
    compared = ends[out_i] == -ends[out_j]
    return out_i, out_j, label_pairs(attributes, out_i, out_j, compared)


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
) -> Pairs:
    """Training and held-out comparisons: each among its own split of the meshes.

    Args:
        ends: (N, A) int8 ends.
        attributes: (N, A) ground truth.
        mesh_split: (N,) uint8 from `split_meshes`.
        n_pairs: P in all; round(holdout * P) of them held out.
        label_noise: fraction of the training labels flipped.

    Returns:
        The pairs, training pairs first.
    """
    n_hold = int(round(holdout * n_pairs))
    parts = []
    for s, count in ((TRAIN, n_pairs - n_hold), (HOLDOUT, n_hold)):
        i, j, lab = sample_pairs(ends, attributes, np.flatnonzero(mesh_split == s), count, rng)
        parts.append((i, j, lab, np.full(count, s, np.uint8)))
    i, j, labels, split = (np.concatenate(x) for x in zip(*parts, strict=True))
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
