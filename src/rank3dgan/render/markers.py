"""A mesh with some of its vertices marked: small coloured balls and their names, to check
landmarks by eye (``rank3dgan structure propose`` writes one).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rank3dgan.render.grid import _font
from rank3dgan.render.raster import (
    RenderStyle,
    _check_faces,
    _check_verts,
    _vertex_normals,
    mesh_bounds,
    project_points,
    render_views,
    view_basis,
)

MARKER_COLOR = (0.9, 0.12, 0.1)
"""Albedo of the marker balls (red on the default blue-grey surface)."""


def _ball(subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: (B, 3) vertices and (G, 3) outward faces."""
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(ball.vertices, np.float64), np.asarray(ball.faces, np.int64)


def add_markers(
    verts: np.ndarray, faces: np.ndarray, ids: Sequence[int], radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh with a ball at each marked vertex, and per-face colours.

    Args:
        verts: (V, 3) positions.
        faces: (F, 3) vertex ids.
        ids: (M,) marked vertex ids.
        radius: the balls' radius, in the mesh's units.

    Returns:
        verts (V + M B, 3), faces (F + M G, 3) and face colours (F + M G, 3) in [0, 1]: the
        mesh in the default style colour, the balls in `MARKER_COLOR`.
    """
    ids = np.asarray(ids, dtype=np.int64)
    ball_verts, ball_faces = _ball()
    centres = verts[ids]  # (M, 3)
    balls = (centres[:, None, :] + radius * ball_verts[None]).reshape(-1, 3)  # (M B, 3)
    offsets = len(verts) + len(ball_verts) * np.arange(len(ids))  # (M,)
    ball_faces = (ball_faces[None] + offsets[:, None, None]).reshape(-1, 3)  # (M G, 3)
    colors = np.concatenate(
        [
            np.broadcast_to(RenderStyle().color, (len(faces), 3)),
            np.broadcast_to(MARKER_COLOR, (len(ball_faces), 3)),
        ]
    )
    return np.concatenate([verts, balls]), np.concatenate([faces, ball_faces]), colors


def render_marked(
    verts: Any,
    faces: Any,
    ids: Sequence[int],
    labels: Sequence[str],
    views: Sequence[str] = ("front", "back", "left", "right"),
    size: int = 320,
    up_axis: str = "z",
    front_axis: str | None = None,
    radius: float | None = None,
) -> np.ndarray:
    """Render a mesh with marked vertices as red balls, each named where it is seen.

    A label is written beside its ball in every view where the surface there faces the camera
    and the ball's centre is not hidden.

    Args:
        verts: (V, 3) positions.
        faces: (F, 3) vertex ids.
        ids: (M,) marked vertex ids.
        labels: M names.
        views: views side by side (see `render_views`).
        size: side of each view in pixels.
        up_axis: world axis drawn upwards.
        front_axis: world direction the mesh faces.
        radius: ball radius (default 1.5 % of the mesh's bounding-box diagonal).

    Returns:
        (size, size * len(views), 3) uint8 RGB image.
    """
    from PIL import Image, ImageDraw

    verts = _check_verts(verts)
    faces = _check_faces(faces, len(verts))
    ids = np.asarray(ids, dtype=np.int64)
    if len(labels) != len(ids):
        raise ValueError(f"labels must name every marked vertex ({len(ids)}), got {len(labels)}")
    if len(ids) and (ids.min() < 0 or ids.max() >= len(verts)):
        raise ValueError(f"marked vertex ids must be in 0..{len(verts) - 1}")
    bounds = mesh_bounds([verts])
    if radius is None:
        radius = 0.015 * float(np.linalg.norm(bounds[1] - bounds[0]))
    all_verts, all_faces, colors = add_markers(verts, faces, ids, radius)
    image = render_views(
        all_verts, all_faces, views, size, up_axis, front_axis, bounds, face_colors=colors
    )
    pixels = project_points(verts[ids], bounds, views, size, up_axis, front_axis)  # (M, views, 2)
    normals = _vertex_normals(verts, faces)[1][ids]  # (M, 3)
    views = (views,) if isinstance(views, str) else tuple(views)
    toward = np.stack([view_basis(v, up_axis, front_axis)[2] for v in views])  # (views, 3)
    facing = normals @ toward.T > 0  # (M, views): the surface there faces the camera
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    font = _font(max(10, size // 28))
    gap = 3 + size // 40  # pixels between a ball's centre and its label
    for m, label in enumerate(labels):
        for k, (x, y) in enumerate(pixels[m]):
            col, row = int(x), int(y)
            if not (facing[m, k] and 0 <= row < image.shape[0] and 0 <= col < image.shape[1]):
                continue
            r, g, _ = image[row, col].astype(int)
            if r - g < 40:  # the ball's centre is hidden behind the surface in this view
                continue
            draw.text((x + gap, y), str(label), fill=(20, 20, 20), font=font, anchor="lm")
    return np.asarray(picture)
