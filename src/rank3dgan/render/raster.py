"""One mesh in named orthographic views: input checks, view bases, the z-buffer rasteriser and
Lambert shading, up to ``render_views``.

The rasteriser is vectorised over triangles: every triangle's clipped pixel bounding box is expanded
into candidate fragments with ``np.repeat``, barycentric coordinates decide coverage, and a sort by
(pixel, depth) keeps the nearest fragment of every pixel. Shading then runs once per covered pixel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

VIEWS = ("front", "back", "left", "right", "side")
"""View names; ``side`` means ``left``: the camera on the body's left, profile facing image left."""

_DEFAULT_FRONT = {"z": "-y", "y": "+z", "x": "+y"}


@dataclass(frozen=True)
class RenderStyle:
    """How a mesh is drawn; the same style for every mesh of a grid."""

    color: tuple[float, float, float] = (0.66, 0.72, 0.82)
    """Surface albedo as RGB in [0, 1]."""
    ambient: float = 0.22
    """Fraction of the albedo shown even where no light falls (0 = pure Lambert)."""
    light: tuple[float, float, float] = (-0.35, 0.45, 1.0)
    """Direction towards the light in view coordinates (right, up, towards the camera): upper left
    front, the same in every view."""
    smooth: bool = True
    """Interpolate area-weighted vertex normals (True) or shade each face flat (False)."""
    antialias: int = 2
    """Supersampling factor per axis; 1 turns anti-aliasing off."""
    margin: float = 0.06
    """Empty border around the bounds, as a fraction of the view size."""


# ----------------------------------------------------------------------------------------------
# Input checks


def _as_numpy(x: Any) -> np.ndarray:
    """A numpy array from a numpy array, list or (CPU or GPU) torch tensor."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _check_verts(verts: Any, name: str = "verts") -> np.ndarray:
    verts = _as_numpy(verts)
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise ValueError(f"{name} must have shape (V, 3), got {verts.shape}")
    if not np.issubdtype(verts.dtype, np.number):
        raise ValueError(f"{name} must be numeric, got dtype {verts.dtype}")
    verts = verts.astype(np.float64)
    if not np.isfinite(verts).all():
        raise ValueError(f"{name} contains NaN or infinite coordinates")
    return verts


def _check_faces(faces: Any, num_verts: int) -> np.ndarray:
    faces = _as_numpy(faces)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3) of vertex indices, got {faces.shape}")
    if faces.size and not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"faces must hold integer vertex indices, got dtype {faces.dtype}")
    faces = faces.astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= num_verts):
        raise ValueError(
            f"faces index vertices {faces.min()}..{faces.max()}, but verts has {num_verts} rows"
        )
    return faces


def _check_bounds(bounds: Any) -> np.ndarray:
    bounds = _as_numpy(bounds).astype(np.float64)
    if bounds.shape != (2, 3):
        raise ValueError(f"bounds must have shape (2, 3) = (min xyz, max xyz), got {bounds.shape}")
    if not np.isfinite(bounds).all() or (bounds[1] < bounds[0]).any():
        raise ValueError(f"bounds must be finite with max >= min, got {bounds.tolist()}")
    return bounds


def _axis_vector(axis: str) -> np.ndarray:
    """Unit vector (3,) of an axis name such as ``"z"``, ``"+z"`` or ``"-y"``."""
    text = axis.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    letter = text.lstrip("+-")
    if letter not in ("x", "y", "z") or len(text) - len(letter) > 1:
        raise ValueError(
            f"axis must be one of x, y, z with an optional sign (e.g. '-y'), got {axis!r}"
        )
    vector = np.zeros(3)
    vector["xyz".index(letter)] = sign
    return vector


def view_basis(view: str, up_axis: str = "z", front_axis: str | None = None) -> np.ndarray:
    """World-to-view rotation of one named view.

    Args:
        view: one of ``VIEWS``.
        up_axis: world axis drawn upwards, e.g. ``"z"`` (Anny) or ``"y"``.
        front_axis: world direction the object faces; ``None`` picks ``"-y"`` for Z up and ``"+z"``
            for Y up.

    Returns:
        (3, 3) rows ``right, up, back``: view coordinates are ``verts @ basis.T``, with ``back``
        pointing towards the camera (larger is nearer).
    """
    up = _axis_vector(up_axis)
    if front_axis is None:
        front_axis = _DEFAULT_FRONT[up_axis.strip().lower().lstrip("+-")]
    front = _axis_vector(front_axis)
    if abs(front @ up) > 0.5:
        raise ValueError(f"front_axis {front_axis!r} must be perpendicular to up_axis {up_axis!r}")
    body_right = np.cross(front, up)  # the object's own right hand side
    looks = {"front": -front, "back": front, "left": body_right, "side": body_right}
    looks["right"] = -body_right
    if view not in looks:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    forward = looks[view]  # the camera's viewing direction
    return np.stack([np.cross(forward, up), up, -forward])


# ----------------------------------------------------------------------------------------------
# Rasteriser


def rasterize_triangles(
    points: np.ndarray, faces: np.ndarray, height: int, width: int, max_fragments: int = 1 << 22
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest triangle under every pixel centre (a z-buffer), vectorised over triangles.

    Pixel ``(row, col)`` has its centre at ``x = col + 0.5, y = row + 0.5``. A centre on a shared
    edge belongs to both triangles; of equally near fragments the lower face index wins.

    Args:
        points: (V, 3) ``x, y`` in pixel units (x right, y down) and ``depth`` (smaller is nearer).
        faces: (F, 3) vertex indices.
        height: image rows H.
        width: image columns W.
        max_fragments: candidate fragments handled at once; bounds the memory used.

    Returns:
        face_index: (H, W) int64, the visible face, -1 where no triangle covers the pixel.
        bary: (H, W, 3) float64 barycentric coordinates in that face (0 where empty).
        depth: (H, W) float64 interpolated depth (+inf where empty).
    """
    tri = points[faces]  # (F, 3 corners, 3 coords)
    x0, y0 = tri[:, 0, 0], tri[:, 0, 1]
    e1x, e1y = tri[:, 1, 0] - x0, tri[:, 1, 1] - y0
    e2x, e2y = tri[:, 2, 0] - x0, tri[:, 2, 1] - y0
    area = e1x * e2y - e2x * e1y  # twice the signed area
    # Pixel centres inside each bounding box, clipped to the image.
    col_min = np.clip(np.ceil(tri[:, :, 0].min(axis=1) - 0.5), 0, width).astype(np.int64)
    col_max = np.clip(np.floor(tri[:, :, 0].max(axis=1) - 0.5), -1, width - 1).astype(np.int64)
    row_min = np.clip(np.ceil(tri[:, :, 1].min(axis=1) - 0.5), 0, height).astype(np.int64)
    row_max = np.clip(np.floor(tri[:, :, 1].max(axis=1) - 0.5), -1, height - 1).astype(np.int64)
    box_cols = np.maximum(col_max - col_min + 1, 0)
    counts = box_cols * np.maximum(row_max - row_min + 1, 0)
    kept = np.flatnonzero((counts > 0) & (np.abs(area) > 1e-12))
    with np.errstate(divide="ignore"):
        inv_area = 1.0 / area
    z0, dz1, dz2 = tri[:, 0, 2], tri[:, 1, 2] - tri[:, 0, 2], tri[:, 2, 2] - tri[:, 0, 2]

    zbuf = np.full(height * width, np.inf)
    fbuf = np.full(height * width, -1, dtype=np.int64)
    b1buf = np.zeros(height * width)
    b2buf = np.zeros(height * width)
    cum = np.cumsum(counts[kept])
    start = 0
    while start < kept.size:
        done = cum[start - 1] if start else 0
        stop = max(int(np.searchsorted(cum, done + max_fragments, side="right")), start + 1)
        chunk = kept[start:stop]
        start = stop
        chunk_counts = counts[chunk]
        fi = np.repeat(chunk, chunk_counts)  # (N,) face of every candidate fragment
        offset = np.arange(fi.size) - np.repeat(
            np.cumsum(chunk_counts) - chunk_counts, chunk_counts
        )
        row, col = np.divmod(offset, box_cols[fi])
        row += row_min[fi]
        col += col_min[fi]
        dx = col + 0.5 - x0[fi]
        dy = row + 0.5 - y0[fi]
        b1 = (dx * e2y[fi] - e2x[fi] * dy) * inv_area[fi]
        b2 = (e1x[fi] * dy - dx * e1y[fi]) * inv_area[fi]
        inside = (b1 >= -1e-9) & (b2 >= -1e-9) & (b1 + b2 <= 1 + 1e-9)
        fi, b1, b2 = fi[inside], b1[inside], b2[inside]
        pixel = row[inside] * width + col[inside]
        z = z0[fi] + b1 * dz1[fi] + b2 * dz2[fi]
        # Nearest fragment of each pixel within the chunk (lexsort is stable: lower face wins ties).
        order = np.lexsort((z, pixel))
        sorted_pixel = pixel[order]
        first = np.ones(order.size, dtype=bool)
        first[1:] = sorted_pixel[1:] != sorted_pixel[:-1]
        win = order[first]
        pixel, z = pixel[win], z[win]
        nearer = z < zbuf[pixel]  # strict: earlier chunks (lower faces) win ties
        pixel, win = pixel[nearer], win[nearer]
        zbuf[pixel] = z[nearer]
        fbuf[pixel] = fi[win]
        b1buf[pixel] = b1[win]
        b2buf[pixel] = b2[win]

    covered = fbuf >= 0
    bary = np.zeros((height * width, 3))
    bary[covered, 0] = 1.0 - b1buf[covered] - b2buf[covered]
    bary[covered, 1] = b1buf[covered]
    bary[covered, 2] = b2buf[covered]
    return (
        fbuf.reshape(height, width),
        bary.reshape(height, width, 3),
        zbuf.reshape(height, width),
    )


# ----------------------------------------------------------------------------------------------
# Shading and views


def _vertex_normals(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (F, 3) and area-weighted unit vertex normals (V, 3)."""
    tri = verts[faces]  # (F, 3, 3)
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
    vertex_normals = np.zeros_like(verts)
    for corner in range(3):
        for axis in range(3):
            vertex_normals[:, axis] += np.bincount(
                faces[:, corner], weights=face_normals[:, axis], minlength=len(verts)
            )
    for normals in (face_normals, vertex_normals):
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        np.divide(normals, length, out=normals, where=length > 0)
    return face_normals, vertex_normals


def _projected_frame(
    bounds: np.ndarray, bases: Sequence[np.ndarray], size: int, margin: float
) -> tuple[float, list[np.ndarray]]:
    """One scale (pixels per unit) for all views, and each view's centre (right, up) in units."""
    corners = np.array(
        [[bounds[i, 0], bounds[j, 1], bounds[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )  # (8, 3)
    centre = bounds.mean(axis=0)
    half = max(float(np.abs((corners - centre) @ basis[:2].T).max()) for basis in bases)
    scale = 0.5 * size * (1.0 - 2.0 * margin) / (half if half > 0 else 1.0)
    return scale, [basis[:2] @ centre for basis in bases]


def _shade_view(
    verts: np.ndarray,
    faces: np.ndarray,
    normals: tuple[np.ndarray, np.ndarray],
    basis: np.ndarray,
    centre: np.ndarray,
    scale: float,
    size: int,
    style: RenderStyle,
    face_colors: np.ndarray | None = None,
) -> np.ndarray:
    """One view as a float image (size, size, 3) in [0, 1]; ``face_colors`` (F, 3) or None."""
    view = verts @ basis.T  # (V, 3) right, up, back
    points = np.empty_like(view)
    points[:, 0] = (view[:, 0] - centre[0]) * scale + 0.5 * size
    points[:, 1] = 0.5 * size - (view[:, 1] - centre[1]) * scale
    points[:, 2] = -view[:, 2]  # depth: smaller is nearer the camera
    face_index, bary, _ = rasterize_triangles(points, faces, size, size)
    image = np.ones((size, size, 3))
    covered = face_index >= 0
    if not covered.any():
        return image
    face = face_index[covered]  # (P,)
    face_normals, vertex_normals = normals
    if style.smooth:
        corner_normals = vertex_normals[faces[face]]  # (P, 3 corners, 3)
        normal = np.einsum("pc,pcd->pd", bary[covered], corner_normals)
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where(length > 0, normal / np.maximum(length, 1e-300), face_normals[face])
    else:
        normal = face_normals[face]
    normal = normal @ basis.T  # view coordinates
    # Two-sided lighting: a face seen from behind is lit as if it faced the camera.
    facing = np.where(face_normals[face] @ basis[2] < 0, -1.0, 1.0)
    light = np.asarray(style.light, dtype=np.float64)
    light = light / np.linalg.norm(light)
    lambert = np.clip((normal @ light) * facing, 0.0, 1.0)
    intensity = style.ambient + (1.0 - style.ambient) * lambert  # (P,)
    albedo = np.asarray(style.color)[None, :] if face_colors is None else face_colors[face]
    image[covered] = intensity[:, None] * albedo
    return image


def mesh_bounds(meshes: Sequence[Any] | np.ndarray) -> np.ndarray:
    """Axis-aligned box around all vertices of all meshes.

    Args:
        meshes: (M, V, 3) array or a list of (V_m, 3) vertex arrays.

    Returns:
        (2, 3) min and max xyz.
    """
    arrays = [_check_verts(m, f"meshes[{i}]") for i, m in enumerate(_mesh_list(meshes))]
    stacked = np.concatenate(arrays, axis=0)
    if stacked.size == 0:
        raise ValueError("meshes have no vertices")
    return np.stack([stacked.min(axis=0), stacked.max(axis=0)])


def render_views(
    verts: Any,
    faces: Any,
    views: Sequence[str] = ("front", "side"),
    size: int = 256,
    up_axis: str = "z",
    front_axis: str | None = None,
    bounds: Any = None,
    style: RenderStyle = RenderStyle(),
    face_colors: Any = None,
) -> np.ndarray:
    """Render one mesh in several orthographic views placed side by side, on white.

    Every view uses one scale (pixels per metre), so front and side are directly comparable.

    Args:
        verts: (V, 3) vertex positions (numpy array or torch tensor).
        faces: (F, 3) vertex indices.
        views: names from ``VIEWS``, left to right.
        size: side of each square view in pixels.
        up_axis: world axis drawn upwards (``"z"`` for Anny bodies, ``"y"`` for many face meshes).
        front_axis: world direction the mesh faces; ``None`` picks ``"-y"`` for Z up and ``"+z"``
            for Y up.
        bounds: (2, 3) min and max xyz framed by the camera; ``None`` frames this mesh. Pass the
            bounds of a whole set (``mesh_bounds``) to draw every mesh with the same camera.
        style: colour, light and anti-aliasing.
        face_colors: (F, 3) RGB albedo in [0, 1] per face (e.g. to mark points), instead of
            ``style.color``; ``None`` draws every face in ``style.color``.

    Returns:
        (size, size * len(views), 3) uint8 RGB image.
    """
    verts = _check_verts(verts)
    faces = _check_faces(faces, len(verts))
    if face_colors is not None:
        face_colors = _as_numpy(face_colors).astype(np.float64)
        if face_colors.shape != (len(faces), 3):
            raise ValueError(
                f"face_colors must have shape (F, 3) = ({len(faces)}, 3), got {face_colors.shape}"
            )
    views = _check_views(views)
    if int(size) < 1 or int(style.antialias) < 1:
        raise ValueError(f"size and antialias must be positive, got {size} and {style.antialias}")
    bounds = mesh_bounds([verts]) if bounds is None else _check_bounds(bounds)
    bases = [view_basis(view, up_axis, front_axis) for view in views]
    factor = int(style.antialias)
    big = int(size) * factor
    scale, centres = _projected_frame(bounds, bases, big, style.margin)
    normals = _vertex_normals(verts, faces)
    tiles = [
        _shade_view(verts, faces, normals, basis, centre, scale, big, style, face_colors)
        for basis, centre in zip(bases, centres, strict=True)
    ]
    image = np.concatenate(tiles, axis=1)  # (big, big * views, 3)
    if factor > 1:  # box-filter the supersampled image down
        image = image.reshape(size, factor, size * len(views), factor, 3).mean(axis=(1, 3))
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def project_points(
    points: Any,
    bounds: Any,
    views: Sequence[str] = ("front", "side"),
    size: int = 256,
    up_axis: str = "z",
    front_axis: str | None = None,
    style: RenderStyle = RenderStyle(),
) -> np.ndarray:
    """Where points land in the picture `render_views` draws with the same camera.

    Args:
        points: (M, 3) positions.
        bounds: (2, 3) the box `render_views` framed (its default is ``mesh_bounds([verts])``).
        views, size, up_axis, front_axis, style: as given to `render_views`.

    Returns:
        (M, len(views), 2) float ``x, y`` pixel coordinates in the whole picture (x right, y
        down; view k spans columns ``k * size`` to ``(k + 1) * size``).
    """
    points = _check_verts(points, "points")
    bounds = _check_bounds(bounds)
    views = _check_views(views)
    bases = [view_basis(view, up_axis, front_axis) for view in views]
    scale, centres = _projected_frame(bounds, bases, int(size), style.margin)
    pixels = np.empty((len(points), len(views), 2))
    for k, (basis, centre) in enumerate(zip(bases, centres, strict=True)):
        view = points @ basis.T  # (M, 3) right, up, back
        pixels[:, k, 0] = (view[:, 0] - centre[0]) * scale + (k + 0.5) * size
        pixels[:, k, 1] = 0.5 * size - (view[:, 1] - centre[1]) * scale
    return pixels


def _check_views(views: Sequence[str] | str) -> tuple[str, ...]:
    views = (views,) if isinstance(views, str) else tuple(views)
    if not views:
        raise ValueError("views must name at least one view, e.g. ('front', 'side')")
    return views


def _mesh_list(meshes: Sequence[Any] | np.ndarray) -> list[Any]:
    if hasattr(meshes, "detach") or isinstance(meshes, np.ndarray):
        array = _as_numpy(meshes)
        if array.ndim != 3 or array.shape[2] != 3:
            raise ValueError(f"meshes must have shape (M, V, 3), got {array.shape}")
        return list(array)
    return list(meshes)
