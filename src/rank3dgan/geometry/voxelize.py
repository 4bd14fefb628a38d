"""Occupancy grids of closed meshes, and meshes of occupancy grids (marching cubes).

A grid covers a fixed axis-aligned box [lo, hi] with ``res`` cells per axis (cells may be
boxes rather than cubes when the sides differ); cell (i, j, k) is occupied when its centre
lies inside the mesh. Inside is decided by ray parity: a ray along +z through each (i, j)
column centre crosses the surface at known heights, and a centre is inside when an odd number
of crossings lie below it. The ray positions are nudged by a tiny irrational offset so that no
ray meets an edge or a vertex exactly.

    occ = voxelize(verts, faces, lo, hi, 32)            # (32, 32, 32) bool
    v, f = occupancy_mesh(occ.astype(float), lo, hi)    # closed triangle mesh, metres
"""

from __future__ import annotations

import numpy as np

_NUDGE = (np.sqrt(2.0) - 1.0) * 1e-6


def cell_size(lo: np.ndarray, hi: np.ndarray, res: int) -> np.ndarray:
    """(3,) sides of one cell of the grid over [lo, hi]."""
    return (np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)) / res


def voxelize(
    verts: np.ndarray, faces: np.ndarray, lo: np.ndarray, hi: np.ndarray, res: int
) -> np.ndarray:
    """Occupancy of a closed mesh on a res^3 grid over the box [lo, hi].

    Args:
        verts: (V, 3) positions (any units, the box's).
        faces: (F, 3) int, a closed surface (an open one gives parity errors where it is open).
        lo: (3,) the box's lower corner.
        hi: (3,) its upper corner.
        res: cells per axis.

    Returns:
        (res, res, res) bool, indexed [x, y, z].
    """
    lo = np.asarray(lo, dtype=np.float64)
    h = cell_size(lo, hi, res)
    tri = np.asarray(verts, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]  # (F, 3, 3)
    # Column index ranges each triangle's xy bounding box covers (centres at lo + (i + 0.5) h).
    g = (tri[..., :2] - lo[:2]) / h[:2] - 0.5 - _NUDGE  # (F, 3, 2) in column units
    first = np.clip(np.ceil(g.min(axis=1)), 0, res).astype(np.int64)  # (F, 2)
    last = np.clip(np.floor(g.max(axis=1)), -1, res - 1).astype(np.int64)
    nx = np.maximum(last[:, 0] - first[:, 0] + 1, 0)
    ny = np.maximum(last[:, 1] - first[:, 1] + 1, 0)
    counts = nx * ny
    face = np.repeat(np.arange(len(tri)), counts)  # one entry per (triangle, column) candidate
    offset = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ix = first[face, 0] + offset // np.maximum(ny[face], 1)
    iy = first[face, 1] + offset % np.maximum(ny[face], 1)
    # 2D barycentric coordinates of the column centre in the projected triangle.
    p = np.stack([ix, iy], axis=1) + 0.5 + _NUDGE  # in cell units from lo
    t = (tri[face, :, :2] - lo[:2]) / h[:2]  # (C, 3, 2)
    e1, e2, q = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0], p - t[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    ok = np.abs(det) > 1e-14
    det = np.where(ok, det, 1.0)
    b1 = (q[:, 0] * e2[:, 1] - q[:, 1] * e2[:, 0]) / det
    b2 = (e1[:, 0] * q[:, 1] - e1[:, 1] * q[:, 0]) / det
    hit = ok & (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1)
    z = tri[face, 0, 2] + b1 * (tri[face, 1, 2] - tri[face, 0, 2])
    z = z + b2 * (tri[face, 2, 2] - tri[face, 0, 2])
    # The first cell whose centre is above the crossing toggles the parity of the cells above.
    k = np.ceil((z - lo[2]) / h[2] - 0.5)
    hit &= k < res
    k = np.clip(k, 0, res).astype(np.int64)
    toggles = np.zeros((res, res, res + 1), dtype=np.int64)
    np.add.at(toggles, (ix[hit], iy[hit], k[hit]), 1)
    return (np.cumsum(toggles, axis=2)[..., :res] % 2).astype(bool)


def occupancy_mesh(
    values: np.ndarray, lo: np.ndarray, hi: np.ndarray, level: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """The level set of a grid of cell values (occupancy probabilities) as a closed mesh.

    The grid is padded with one empty cell on every side, so the surface is closed even where
    the shape touches the box. Normals point out (faces are counter-clockwise from outside).

    Args:
        values: (R, R, R) values at cell centres, indexed [x, y, z].
        lo: (3,) the grid box's lower corner.
        hi: (3,) its upper corner.
        level: the iso value.

    Returns:
        verts (V, 3) float32, faces (F, 3) int64; both empty when no cell reaches ``level``.
    """
    from skimage.measure import marching_cubes

    v = np.asarray(values, dtype=np.float32)
    if not (v.max() > level and v.min() < level):
        return np.zeros((0, 3), dtype=np.float32), np.zeros((0, 3), dtype=np.int64)
    padded = np.pad(v, 1, constant_values=0.0)
    h = cell_size(lo, hi, v.shape[0])
    verts, faces, _, _ = marching_cubes(padded, level=level, spacing=tuple(h))
    # Padded index 0 is the cell centre at lo - h / 2.
    verts = verts + np.asarray(lo) - h / 2
    return verts.astype(np.float32), faces[:, ::-1].astype(np.int64).copy()
