"""Sparse sampling (W) and lift (L) operators between meshes and multi-chart tensors.

Layout: a multi-chart tensor is ``(K, 3, n, n)``; operators act on its channel-last flattening
``(K * n * n, 3)`` where row ``k * n^2 + i * n + j`` is pixel ``(i, j)`` of chart ``k``.

* ``W`` (K n^2, V): 3 barycentric weights a row, from the template's flattenings, so the charts
  of any mesh in correspondence are ``W @ verts`` (docs/charts.md).
* ``L`` (V, K n^2): bilinear lift at each vertex's flat position in every chart, blended over
  charts with tau = (flat 1-ring area) / (3-D 1-ring area), normalised over charts; for
  generated charts each cone vertex is replaced by its 1-ring mean (tau is singular there).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from rank3dgan.geometry.flatten import Flattening
from rank3dgan.geometry.laplacian import face_areas
from rank3dgan.geometry.raster import rasterize

DEFAULT_TAU_POWER = 2.0


def sampling_matrix(
    faces: np.ndarray, flattenings: Sequence[Flattening], n: int, n_verts: int
) -> sp.csr_matrix:
    """Build W by rasterising every chart's flat cover.

    Args:
        faces: shape (F, 3).
        flattenings: K flattenings of the template.
        n: grid size.
        n_verts: V.

    Returns:
        W, sparse (K n^2, V), float64, 3 non-zeros a row summing to 1.
    """
    rows, cols, vals = [], [], []
    for k, flat in enumerate(flattenings):
        face, bary = rasterize(flat.corners, flat.kind, n)
        pixel = k * n * n + np.arange(n * n)
        rows.append(np.repeat(pixel, 3))
        cols.append(faces[face.reshape(-1)].reshape(-1))
        vals.append(bary.reshape(-1))
    matrix = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(flattenings) * n * n, n_verts),
    )
    matrix.eliminate_zeros()
    return matrix


def vertex_ring_areas(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """3-D area of every vertex's 1-ring (sum of incident face areas), shape (V,)."""
    areas = face_areas(verts, faces)
    return np.bincount(faces.reshape(-1), np.repeat(areas, 3), minlength=len(verts))


def flat_ring_areas(flat: Flattening, n_verts: int) -> np.ndarray:
    """Flat area of every vertex's 1-ring in one chart, shape (V,)."""
    z0, z1, z2 = flat.corners.T
    areas = 0.5 * np.abs(((z1 - z0).conjugate() * (z2 - z0)).imag)
    return np.bincount(flat.faces.reshape(-1), np.repeat(areas, 3), minlength=n_verts)


def tau_weights(
    verts: np.ndarray,
    faces: np.ndarray,
    flattenings: Sequence[Flattening],
    power: float = DEFAULT_TAU_POWER,
) -> np.ndarray:
    """Chart blending weights tau_v^k (raised to ``power``), normalised over charts.

    tau = (flat 1-ring area) / (3-D 1-ring area) is the chart's local magnification: the larger,
    the more pixels describe the vertex's neighbourhood. The reference blends with power 1;
    a higher power leans on the best-resolved chart (measured on the 12.4k anny body at 64^2,
    22 charts: mean round-trip error 2.01 mm at power 1, 1.71 at 2, 1.67 at 3).

    A cone vertex sits exactly on a pixel of the charts it is a cone of, so it takes its value
    from those charts only (equal weights): the lift is exact there.

    Args:
        verts: template vertices, shape (V, 3).
        faces: shape (F, 3).
        flattenings: K flattenings.
        power: exponent applied to tau before normalising.

    Returns:
        tau, shape (K, V), each column summing to 1.
    """
    ring3d = vertex_ring_areas(verts, faces)
    tau = (np.stack([flat_ring_areas(f, len(verts)) for f in flattenings]) / ring3d) ** power
    is_cone = np.zeros(tau.shape, dtype=bool)
    for k, flat in enumerate(flattenings):
        is_cone[k, list(flat.cones)] = True
    cone_columns = is_cone.any(axis=0)
    tau[:, cone_columns] = is_cone[:, cone_columns]
    return tau / tau.sum(axis=0, keepdims=True)


def chart_density(
    verts: np.ndarray, faces: np.ndarray, flattenings: Sequence[Flattening]
) -> np.ndarray:
    """Relative flat density rho = (flat 1-ring / 4) / (3-D 1-ring / total area), shape (K, V).

    1 means the chart spreads the surface uniformly; tiny values mean the vertex's region is
    crushed below the grid's resolution in that chart.
    """
    ring3d = vertex_ring_areas(verts, faces)
    total = face_areas(verts, faces).sum()
    flat = np.stack([flat_ring_areas(f, len(verts)) for f in flattenings])
    return (flat / 4.0) / (ring3d / total)


def bilinear_lift_matrix(flat: Flattening, n: int) -> sp.csr_matrix:
    """Periodic bilinear interpolation of one chart at every vertex's flat position.

    Args:
        flat: the chart's flattening.
        n: grid size.

    Returns:
        Sparse (V, n^2) matrix, 4 non-zeros a row.
    """
    z = flat.vertex_positions
    u = np.mod(z.real + 3.0, 4.0) * (n / 4.0)  # column coordinate in [0, n)
    v = np.mod(z.imag + 3.0, 4.0) * (n / 4.0)  # row coordinate
    j0, i0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - j0, v - i0
    j0, i0 = j0 % n, i0 % n
    j1, i1 = (j0 + 1) % n, (i0 + 1) % n
    n_verts = len(z)
    rows = np.repeat(np.arange(n_verts), 4)
    cols = np.stack([i0 * n + j0, i0 * n + j1, i1 * n + j0, i1 * n + j1], axis=1).reshape(-1)
    vals = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], 1).reshape(-1)
    matrix = sp.csr_matrix((vals, (rows, cols)), shape=(n_verts, n * n))
    matrix.sum_duplicates()
    return matrix


def cone_smoothing_matrix(faces: np.ndarray, n_verts: int, cones: np.ndarray) -> sp.csr_matrix:
    """Identity, except each cone vertex's row is the mean of its 1-ring neighbours.

    Args:
        faces: shape (F, 3).
        n_verts: V.
        cones: vertex ids to smooth, shape (C,).

    Returns:
        Sparse (V, V) matrix.
    """
    i = faces.reshape(-1)
    j = np.roll(faces, -1, axis=1).reshape(-1)
    adjacency = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n_verts, n_verts)).tocsr()
    adjacency = ((adjacency + adjacency.T) > 0).astype(np.float64)
    mean = sp.diags(1.0 / np.asarray(adjacency.sum(axis=1)).ravel()) @ adjacency
    is_cone = np.zeros(n_verts, dtype=bool)
    is_cone[np.asarray(cones, dtype=np.int64)] = True
    keep = sp.diags((~is_cone).astype(np.float64))
    return (keep + sp.diags(is_cone.astype(np.float64)) @ mean).tocsr()


def lift_matrix(
    verts: np.ndarray,
    faces: np.ndarray,
    flattenings: Sequence[Flattening],
    n: int,
    smooth_cones: np.ndarray | None = None,
    tau_power: float = DEFAULT_TAU_POWER,
) -> sp.csr_matrix:
    """Build L: tau-blended bilinear lift of K charts to the template's vertices.

    Args:
        verts: template vertices (for tau), shape (V, 3).
        faces: shape (F, 3).
        flattenings: the template's K flattenings.
        n: grid size.
        smooth_cones: vertex ids replaced by their 1-ring mean (generated charts: all
            landmarks); ``None`` keeps every vertex exact (round trips of real meshes).
        tau_power: exponent of the chart blending weights (see :func:`tau_weights`).

    Returns:
        L, sparse (V, K n^2), rows summing to 1.
    """
    tau = tau_weights(verts, faces, flattenings, tau_power)
    blocks = [sp.diags(tau[k]) @ bilinear_lift_matrix(f, n) for k, f in enumerate(flattenings)]
    matrix = sp.hstack(blocks).tocsr()
    if smooth_cones is not None and len(smooth_cones):
        matrix = (cone_smoothing_matrix(faces, len(verts), smooth_cones) @ matrix).tocsr()
    matrix.eliminate_zeros()
    return matrix


def apply_sampling(matrix: sp.spmatrix, verts: np.ndarray, n: int) -> np.ndarray:
    """Charts of meshes in correspondence: ``W @ verts``.

    Args:
        matrix: W, sparse (K n^2, V).
        verts: shape (V, 3) or (B, V, 3).
        n: grid size.

    Returns:
        Charts, shape (K, 3, n, n) or (B, K, 3, n, n), dtype of ``verts``.
    """
    batch = verts.ndim == 3
    x = verts if batch else verts[None]
    b, v, _ = x.shape
    flat = np.moveaxis(x, 0, 1).reshape(v, b * 3)  # (V, B*3)
    out = (matrix @ flat).astype(verts.dtype, copy=False)  # (K n^2, B*3)
    k = matrix.shape[0] // (n * n)
    charts = out.reshape(k, n, n, b, 3).transpose(3, 0, 4, 1, 2)  # (B, K, 3, n, n)
    return charts if batch else charts[0]


def apply_lift(matrix: sp.spmatrix, charts: np.ndarray) -> np.ndarray:
    """Meshes from charts: ``L @ charts``.

    Args:
        matrix: L, sparse (V, K n^2).
        charts: shape (K, 3, n, n) or (B, K, 3, n, n).

    Returns:
        Vertices, shape (V, 3) or (B, V, 3).
    """
    batch = charts.ndim == 5
    x = charts if batch else charts[None]
    b, k, _, n, _ = x.shape
    flat = x.transpose(1, 3, 4, 0, 2).reshape(k * n * n, b * 3)  # (K n^2, B*3)
    verts = (matrix @ flat).astype(charts.dtype, copy=False).reshape(-1, b, 3)
    verts = verts.transpose(1, 0, 2)  # (B, V, 3)
    return verts if batch else verts[0]
