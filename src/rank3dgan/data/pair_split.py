"""Held-out meshes for sources that bring their own comparisons (a folder's pairs CSV).

An answer between a training and a held-out mesh would leak the held-out mesh into training, so
`split_given_pairs` drops it; answers people gave cost money, so the held-out meshes are chosen
to cut as few answers as possible (`split_meshes_for_pairs`), and every answer still dropped is
named with its CSV line (`dropped_answers_message`). Sources without their own pairs keep the
random `split_meshes`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from rank3dgan.data.errors import SourceError
from rank3dgan.data.pairs import HOLDOUT, TRAIN

SWAP_CANDIDATES = 8
"""Best moves on each side tried together in one swap step of `split_meshes_for_pairs`."""
SEARCH_WORK = 2e7
"""About how many mesh-steps (meshes x growth steps) the seeded growths of
`split_meshes_for_pairs` may take: every mesh is a seed for small folders, a random few for
large ones."""
MIN_SEEDS = 4
"""Seeded growths tried however large the folder."""


def split_meshes_for_pairs(
    n: int,
    holdout: float,
    i: np.ndarray,
    j: np.ndarray,
    answers: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Hold out round(holdout * N) meshes, as `split_meshes`, cutting as few answers as it can.

    Several proposals, the one that cuts fewest answers kept (then the one with most answers
    among the held-out meshes, which stay as held-out pairs):

    * whole pieces first: groups of meshes compared only among themselves (and meshes without
      answers) that fill the held-out count as nearly as possible (a knapsack, most answers
      inside), the rest grown as below;
    * grown one mesh at a time, from nothing and from single meshes (every mesh of a small
      folder, random ones of a large one, `SEARCH_WORK`): each step takes the mesh whose move
      adds the fewest crossing answers (its answers with training meshes minus those with
      held-out ones), ties going to the mesh with more answers among the held-out ones, then
      at random.

    Each is then improved by swapping a held-out and a training mesh while that removes
    crossing answers (Kernighan-Lin).

    Args:
        n: N meshes.
        holdout: fraction held out, in [0, 1).
        i, j: (P,) mesh indices of the given pairs.
        answers: (P,) answers behind each pair (its compared attributes), the cost of cutting it.
        rng: breaks ties.

    Returns:
        (N,) uint8, 1 for the held-out meshes.
    """
    if not 0.0 <= holdout < 1.0:
        raise SourceError(f"holdout must be in [0, 1), got {holdout}")
    split = np.zeros(n, dtype=np.uint8)
    count = int(round(holdout * n))
    if count == 0:
        return split
    weight = sp.coo_matrix((answers.astype(np.float64), (i, j)), shape=(n, n))
    weight = (weight + weight.T).tocsr()  # (N, N) answers between two meshes
    degree = np.asarray(weight.sum(axis=1)).ravel()  # (N,)
    tie = rng.random(n)
    starts = [_whole_pieces(weight, degree, count, rng), np.zeros(n, dtype=bool)]
    seeds = rng.permutation(n)[: max(MIN_SEEDS, int(SEARCH_WORK // (count * n)))]
    for v in np.sort(seeds):
        starts.append(np.arange(n) == v)
    best = None
    for start in starts:
        held = _grow(weight, degree, start, count, tie)
        to_held = weight @ held.astype(np.float64)
        _swap(weight, degree, to_held, held)
        cut = float(degree[held].sum() - to_held[held].sum())  # answers leaving the held set
        score = (cut, -float(to_held[held].sum()))
        if best is None or score < best[0]:
            best = (score, held)
    split[best[1]] = HOLDOUT
    return split


def _whole_pieces(
    weight: sp.csr_matrix, degree: np.ndarray, count: int, rng: np.random.Generator
) -> np.ndarray:
    """(N,) bool: whole connected pieces of the answer graph, at most `count` meshes in all.

    A 0/1 knapsack over the pieces: the largest total up to `count`, then the most answers
    inside; pieces are taken in random order, so ties fall at random.
    """
    _, piece = connected_components(weight, directed=False)  # (N,) piece of every mesh
    order = rng.permutation(piece.max() + 1)
    sizes = np.bincount(piece)[order]  # (C,)
    inside = np.bincount(piece, weights=degree)[order] / 2.0  # (C,) answers within each piece
    value = np.full(count + 1, -np.inf)  # most answers inside for each exact total size
    value[0] = 0.0
    taken = np.zeros((len(sizes), count + 1), dtype=bool)  # (C, count + 1)
    for c, (size, gain) in enumerate(zip(sizes, inside, strict=True)):
        if size > count:
            continue
        with_c = np.full(count + 1, -np.inf)
        with_c[size:] = value[: count + 1 - size] + gain
        taken[c] = with_c > value
        value = np.maximum(value, with_c)
    total = int(np.flatnonzero(np.isfinite(value)).max())
    chosen = []
    for c in range(len(sizes) - 1, -1, -1):  # walk the table back
        if taken[c, total]:
            chosen.append(order[c])
            total -= int(sizes[c])
    return np.isin(piece, chosen)


def _grow(
    weight: sp.csr_matrix, degree: np.ndarray, held: np.ndarray, count: int, tie: np.ndarray
) -> np.ndarray:
    """Add meshes to `held` (a copy) one at a time until `count`, fewest new crossings first."""
    held = held.copy()
    to_held = weight @ held.astype(np.float64)  # (N,) answers with held-out meshes
    step = degree.max() + 1.0  # integer-valued floats: exact in the combined key
    for _ in range(count - int(held.sum())):
        added = degree - 2.0 * to_held  # crossing answers added by holding a mesh out
        key = (added * step - to_held) * 2.0 + tie
        key[held] = np.inf
        v = int(np.argmin(key))
        held[v] = True
        to_held += weight.getrow(v).toarray().ravel()
    return held


def _swap(weight: sp.csr_matrix, degree: np.ndarray, to_held: np.ndarray, held: np.ndarray) -> None:
    """Swap held-out and training meshes while that removes crossing answers (in place).

    Moving held-out v to training changes the crossing answers by ``2 to_held[v] - degree[v]``,
    training u to held-out by ``degree[u] - 2 to_held[u]``; swapping both adds ``2 w(u, v)``.
    """
    for _ in range(2 * int(held.sum()) + 1):
        out_cost = np.where(held, 2.0 * to_held - degree, np.inf)
        in_cost = np.where(held, np.inf, degree - 2.0 * to_held)
        outs = np.argsort(out_cost, kind="stable")[:SWAP_CANDIDATES]
        ins = np.argsort(in_cost, kind="stable")[:SWAP_CANDIDATES]
        outs, ins = outs[np.isfinite(out_cost[outs])], ins[np.isfinite(in_cost[ins])]
        if not len(outs) or not len(ins):
            return
        pair = weight[outs][:, ins].toarray()  # (S, S) answers between the candidates
        change = out_cost[outs][:, None] + in_cost[ins][None, :] + 2.0 * pair
        a, b = np.unravel_index(int(np.argmin(change)), change.shape)
        if change[a, b] >= 0:
            return
        v, u = int(outs[a]), int(ins[b])
        held[v], held[u] = False, True
        to_held += weight.getrow(u).toarray().ravel() - weight.getrow(v).toarray().ravel()


def crossing(i: np.ndarray, j: np.ndarray, mesh_split: np.ndarray) -> np.ndarray:
    """(P,) bool: the pairs that join a training and a held-out mesh."""
    return (mesh_split[i] == TRAIN) != (mesh_split[j] == TRAIN)


def dropped_answers_message(
    i: np.ndarray,
    j: np.ndarray,
    labels: np.ndarray,
    rows: np.ndarray,
    dropped: np.ndarray,
    mesh_names: Sequence[str],
    attribute_names: Sequence[str],
    file_name: str,
) -> str:
    """A warning naming every answer dropped because it crosses the split, one line each.

    Args:
        i, j: (P,) mesh indices of the given pairs.
        labels: (P, A) int8 labels (1: i has more).
        rows: (P, A) int64 file line of each label (−1: not compared).
        dropped: (P,) bool, the pairs dropped.
        mesh_names: N mesh names.
        attribute_names: A names.
        file_name: the pairs file, as the user knows it.

    Returns:
        The message: a summary line, then ``line L: MORE more ATTRIBUTE than LESS: why``.
    """
    entries = []
    for p, a in zip(*np.nonzero(dropped[:, None] & (labels >= 0)), strict=True):
        more, less = (i[p], j[p]) if labels[p, a] == 1 else (j[p], i[p])
        entries.append(
            (
                int(rows[p, a]),
                f"  {file_name} line {int(rows[p, a])}: {mesh_names[more]} more"
                f" {attribute_names[a]} than {mesh_names[less]}: crosses the train/held-out split",
            )
        )
    entries.sort()
    total = int((rows >= 0).sum())
    head = (
        f"{len(entries)} of the {total} answers from {file_name} were dropped: each compares a"
        " held-out mesh with a training mesh and would leak it into training (the held-out"
        " meshes were chosen to cut as few as possible; --holdout 0 keeps every answer)"
    )
    return "\n".join([head, *(text for _, text in entries)])
