"""Cotangent weights and Laplacian (docs/charts.md).

The flattening energy is ``E = sum_edges w_ij |z_i - z_j|^2`` with ``w_ij = (cot a + cot b) / 2``.
Weights below ``min_weight`` are clamped (the reference clamps at 1e-2): raw weights flip
triangles on jittered meshes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

DEFAULT_MIN_WEIGHT = 1e-2


def face_areas(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas.

    Args:
        verts: shape (V, 3) (or (V, 2) for flat meshes, unsigned).
        faces: shape (F, 3).

    Returns:
        Areas, shape (F,).
    """
    p0, p1, p2 = (verts[faces[:, k]] for k in range(3))
    if verts.shape[1] == 2:
        return 0.5 * np.abs(_cross2(p1 - p0, p2 - p0))
    return 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def corner_cotangents(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Cotangent of every face corner's angle.

    Args:
        verts: shape (V, 3).
        faces: shape (F, 3).

    Returns:
        ``cot[f, k]``: cotangent of the angle at corner ``k`` of face ``f``, shape (F, 3).
        That angle is opposite the edge ``(faces[f, k+1], faces[f, k+2])``.
    """
    cots = np.empty(faces.shape, dtype=np.float64)
    for k in range(3):
        u = verts[faces[:, (k + 1) % 3]] - verts[faces[:, k]]
        v = verts[faces[:, (k + 2) % 3]] - verts[faces[:, k]]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        cots[:, k] = np.einsum("ij,ij->i", u, v) / np.maximum(cross, 1e-300)
    return cots


def edge_weights(
    verts: np.ndarray, faces: np.ndarray, min_weight: float | None = DEFAULT_MIN_WEIGHT
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clamped cotangent weight of every undirected edge.

    Args:
        verts: shape (V, 3).
        faces: shape (F, 3).
        min_weight: weights below this are raised to it; ``None`` keeps raw weights.

    Returns:
        ``(i, j, w)``: edge endpoints with ``i < j`` and weights, each shape (E,).
    """
    n = len(verts)
    cots = corner_cotangents(verts, faces)
    i = np.concatenate([faces[:, (k + 1) % 3] for k in range(3)])
    j = np.concatenate([faces[:, (k + 2) % 3] for k in range(3)])
    half = 0.5 * np.concatenate([cots[:, k] for k in range(3)])
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    key = lo * n + hi
    unique, inverse = np.unique(key, return_inverse=True)
    w = np.bincount(inverse, weights=half)
    if min_weight is not None:
        w = np.maximum(w, min_weight)
    return unique // n, unique % n, w


def cotan_laplacian(
    verts: np.ndarray, faces: np.ndarray, min_weight: float | None = DEFAULT_MIN_WEIGHT
) -> sp.csr_matrix:
    """Positive semi-definite cotangent Laplacian ``L = D - W``.

    Args:
        verts: shape (V, 3).
        faces: shape (F, 3).
        min_weight: clamp for edge weights (see :func:`edge_weights`).

    Returns:
        Sparse (V, V) matrix with ``x^T L x = sum_edges w_ij (x_i - x_j)^2``.
    """
    n = len(verts)
    i, j, w = edge_weights(verts, faces, min_weight)
    off = sp.coo_matrix((-w, (i, j)), shape=(n, n))
    off = off + off.T
    diag = sp.diags(-np.asarray(off.sum(axis=1)).ravel())
    return (off + diag).tocsr()
