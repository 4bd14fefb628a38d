"""Rasterise a flattening's 4 cover copies onto the n x n torus grid (docs/charts.md).

Pixel ``(i, j)`` samples the flat point ``(x_j, y_i)`` with ``x_j = -3 + 4 j / n`` (the row
index is y). The copies tile the torus C / 4Z[i], so every pixel is covered; pixel indices wrap
mod n. Pixels on shared edges or vertices go to the most-inside triangle (largest minimum
barycentric coordinate), the first triangle on exact ties.

The numba kernel is the fast path; :func:`rasterize_numpy` is the vectorised reference and the
fallback when numba is missing.
"""

from __future__ import annotations

import numpy as np

from rank3dgan.geometry.kinds import DISK, SPHERE

INSIDE_TOLERANCE = 1e-9
SNAP = 1e-9

try:  # numba is a dependency, but keep the reference path usable without it
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is absent
    HAVE_NUMBA = False


def cover_copies(corners: np.ndarray, kind: str) -> np.ndarray:
    """The 4 copies of the flat cut mesh that tile the torus.

    Sphere: rotations about the cone a = -1-i, ``R_k(z) = a + (-i)^k (z - a)``.
    Disk: reflections of the square [-1, 1]^2 onto its neighbours: id, (x, -2-y),
    (-2-x, -2-y), (-2-x, y).

    Args:
        corners: flat face-corner positions, shape (F, 3), complex.
        kind: ``"sphere"`` or ``"disk"``.

    Returns:
        Copies, shape (4, F, 3), complex128.
    """
    if kind == SPHERE:
        a = -1 - 1j
        rot = np.array([1, -1j, -1, 1j])[:, None, None]
        return a + rot * (corners[None] - a)
    if kind == DISK:
        x, y = corners.real, corners.imag
        return np.stack(
            [x + 1j * y, x + 1j * (-2 - y), (-2 - x) + 1j * (-2 - y), (-2 - x) + 1j * y]
        )
    raise ValueError(f"unknown chart kind {kind!r}")


def _pixel_coords(corners: np.ndarray, kind: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (column, row) pixel coordinates of all copy triangles, each (4F, 3)."""
    flat = cover_copies(corners, kind).reshape(-1, 3)
    scale = n / 4.0
    return (flat.real + 3.0) * scale, (flat.imag + 3.0) * scale


def _finish(face: np.ndarray, bary: np.ndarray, n_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Check coverage, map copy triangles to faces, clean barycentric coordinates."""
    if (face < 0).any():
        raise RuntimeError(
            f"rasteriser left {int((face < 0).sum())} pixels uncovered; the flattening does not"
            " tile the torus (is it valid?)"
        )
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=-1, keepdims=True)
    # Cones land exactly on pixels: make their barycentric coordinates exactly one-hot.
    hot = bary.argmax(axis=-1)[..., None]
    snap = np.take_along_axis(bary, hot, -1)[..., 0] >= 1.0 - SNAP
    one_hot = np.zeros_like(bary)
    np.put_along_axis(one_hot, hot, 1.0, -1)
    bary = np.where(snap[..., None], one_hot, bary)
    return face % n_faces, bary


def rasterize_numpy(
    corners: np.ndarray, kind: str, n: int, tol: float = INSIDE_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised reference rasteriser (no numba).

    Args:
        corners: flat face-corner positions, shape (F, 3), complex.
        kind: ``"sphere"`` or ``"disk"``.
        n: grid size.
        tol: barycentric tolerance for pixels on edges.

    Returns:
        ``(face, bary)``: the face covering each pixel, shape (n, n) int64, and its
        barycentric coordinates, shape (n, n, 3) float64.
    """
    px, py = _pixel_coords(corners, kind, n)
    j0 = np.ceil(px.min(1) - tol).astype(np.int64)
    j1 = np.floor(px.max(1) + tol).astype(np.int64)
    i0 = np.ceil(py.min(1) - tol).astype(np.int64)
    i1 = np.floor(py.max(1) + tol).astype(np.int64)
    w = np.maximum(j1 - j0 + 1, 0)
    h = np.maximum(i1 - i0 + 1, 0)
    count = w * h
    tri = np.repeat(np.arange(len(px)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    col = j0[tri] + local % w[tri]
    row = i0[tri] + local // w[tri]
    l0, l1, l2 = _barycentric(px[tri], py[tri], row.astype(np.float64), col.astype(np.float64))
    score = np.minimum(np.minimum(l0, l1), l2)
    keep = score >= -tol
    tri, row, col, score = tri[keep], row[keep], col[keep], score[keep]
    bary = np.stack([l0[keep], l1[keep], l2[keep]], axis=1)
    pixel = (row % n) * n + (col % n)
    order = np.lexsort((tri, -score, pixel))
    first = np.ones(len(order), dtype=bool)
    first[1:] = pixel[order[1:]] != pixel[order[:-1]]
    best = order[first]
    face = np.full(n * n, -1, dtype=np.int64)
    out = np.zeros((n * n, 3))
    face[pixel[best]] = tri[best]
    out[pixel[best]] = bary[best]
    return _finish(face.reshape(n, n), out.reshape(n, n, 3), len(corners))


def _barycentric(px, py, i, j):  # noqa: ANN001, ANN202 - arrays or scalars
    """Barycentric coordinates of point (j, i) in triangles (px, py); same formula as kernel."""
    x0, x1, x2 = px[..., 0], px[..., 1], px[..., 2]
    y0, y1, y2 = py[..., 0], py[..., 1], py[..., 2]
    det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    l1 = ((j - x0) * (y2 - y0) - (x2 - x0) * (i - y0)) / det
    l2 = ((x1 - x0) * (i - y0) - (j - x0) * (y1 - y0)) / det
    return 1.0 - l1 - l2, l1, l2


if HAVE_NUMBA:

    @numba.njit(cache=True, nogil=True)
    def _raster_kernel(px, py, n, tol, face, bary, best):  # noqa: ANN001, ANN202
        for t in range(px.shape[0]):
            x0, x1, x2 = px[t, 0], px[t, 1], px[t, 2]
            y0, y1, y2 = py[t, 0], py[t, 1], py[t, 2]
            det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
            if det == 0.0:
                continue
            j0 = int(np.ceil(min(x0, x1, x2) - tol))
            j1 = int(np.floor(max(x0, x1, x2) + tol))
            i0 = int(np.ceil(min(y0, y1, y2) - tol))
            i1 = int(np.floor(max(y0, y1, y2) + tol))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    l1 = ((j - x0) * (y2 - y0) - (x2 - x0) * (i - y0)) / det
                    l2 = ((x1 - x0) * (i - y0) - (j - x0) * (y1 - y0)) / det
                    l0 = 1.0 - l1 - l2
                    score = min(l0, l1, l2)
                    if score < -tol:
                        continue
                    ii = i % n
                    jj = j % n
                    if score > best[ii, jj]:
                        best[ii, jj] = score
                        face[ii, jj] = t
                        bary[ii, jj, 0] = l0
                        bary[ii, jj, 1] = l1
                        bary[ii, jj, 2] = l2


def rasterize(
    corners: np.ndarray, kind: str, n: int, tol: float = INSIDE_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise the flat cover onto the n x n torus grid (numba kernel, numpy fallback).

    Args:
        corners: flat face-corner positions, shape (F, 3), complex.
        kind: ``"sphere"`` or ``"disk"``.
        n: grid size.
        tol: barycentric tolerance for pixels on edges.

    Returns:
        ``(face, bary)``: shapes (n, n) int64 and (n, n, 3) float64.
    """
    if not HAVE_NUMBA:
        return rasterize_numpy(corners, kind, n, tol)
    px, py = _pixel_coords(corners, kind, n)
    face = np.full((n, n), -1, dtype=np.int64)
    bary = np.zeros((n, n, 3))
    best = np.full((n, n), -np.inf)
    _raster_kernel(np.ascontiguousarray(px), np.ascontiguousarray(py), n, tol, face, bary, best)
    return _finish(face, bary, len(corners))
