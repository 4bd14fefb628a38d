"""Many meshes in one picture, and the picture on disk: ``render_grid`` lays out cells with one
shared camera, separator lines and text labels, and ``save_png`` writes the PNG atomically.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rank3dgan.atomic import atomic_path
from rank3dgan.render.raster import RenderStyle, _as_numpy, _mesh_list, mesh_bounds, render_views


def _font(pixels: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=pixels)
    except TypeError:  # Pillow < 10.1 has only the fixed bitmap font
        return ImageFont.load_default()


def render_grid(
    meshes: Sequence[Any] | np.ndarray,
    faces: Any,
    rows: int | None = None,
    cols: int | None = None,
    labels: Sequence[str] | None = None,
    views: Sequence[str] = ("front", "side"),
    size: int = 192,
    up_axis: str = "z",
    front_axis: str | None = None,
    style: RenderStyle = RenderStyle(),  # noqa: B008 (frozen: sharing one default is safe)
) -> np.ndarray:
    """Render meshes in a grid of cells, all with the same camera and scale, with text labels.

    The camera frames the box around all meshes together, so a larger mesh looks larger. Cells are
    filled row by row and separated by 1-pixel grey lines; each label sits above its cell.

    Args:
        meshes: (M, V, 3) array or a list of M (V_m, 3) vertex arrays.
        faces: (F, 3) vertex indices shared by every mesh, or a list of M (F_m, 3) arrays.
        rows: grid rows; ``None`` derives it from ``cols`` (one row if both are ``None``).
        cols: grid columns; ``None`` derives it from ``rows``.
        labels: M short strings such as ``"weight=-1.00"``, or ``None`` for no labels.
        views: views of each mesh, side by side within a cell.
        size: side of each view in pixels.
        up_axis: world axis drawn upwards.
        front_axis: world direction the meshes face (see ``render_views``).
        style: colour, light and anti-aliasing.

    Returns:
        (rows * (label + size) + rows - 1, cols * size * len(views) + cols - 1, 3) uint8 image,
        where ``label`` is the label strip height (0 without labels).
    """
    from PIL import Image, ImageDraw

    mesh_list = _mesh_list(meshes)
    count = len(mesh_list)
    if count == 0:
        raise ValueError("render_grid needs at least one mesh")
    if rows is None and cols is None:
        rows, cols = 1, count
    elif rows is None:
        rows = -(-count // cols)
    elif cols is None:
        cols = -(-count // rows)
    if rows < 1 or cols < 1 or rows * cols < count:
        raise ValueError(f"a {rows} x {cols} grid cannot hold {count} meshes")
    if labels is not None and len(labels) != count:
        raise ValueError(f"labels must hold one string per mesh ({count}), got {len(labels)}")
    faces_of = list(faces) if isinstance(faces, list | tuple) else [faces] * count
    if len(faces_of) != count:
        raise ValueError(f"faces must be one array or one per mesh ({count}), got {len(faces_of)}")
    bounds = mesh_bounds([v for v in mesh_list if len(v)])  # one camera for the whole grid
    views = (views,) if isinstance(views, str) else tuple(views)
    cell_w = size * len(views)
    font_px = max(10, min(16, size // 12))
    strip = font_px + 6 if labels is not None else 0
    height = rows * (strip + size) + rows - 1
    width = cols * cell_w + cols - 1
    canvas = np.full((height, width, 3), 255, dtype=np.uint8)
    for r in range(1, rows):  # separators
        canvas[r * (strip + size + 1) - 1, :] = 200
    for c in range(1, cols):
        canvas[:, c * (cell_w + 1) - 1] = 200
    for index, (verts, mesh_faces) in enumerate(zip(mesh_list, faces_of, strict=True)):
        if len(verts) == 0 or len(mesh_faces) == 0:  # an empty mesh leaves its cell blank
            continue
        r, c = divmod(index, cols)
        top, left = r * (strip + size + 1) + strip, c * (cell_w + 1)
        canvas[top : top + size, left : left + cell_w] = render_views(
            verts, mesh_faces, views, size, up_axis, front_axis, bounds, style
        )
    if labels is None:
        return canvas
    picture = Image.fromarray(canvas)
    draw = ImageDraw.Draw(picture)
    font = _font(font_px)
    for index, label in enumerate(labels):
        r, c = divmod(index, cols)
        centre_x = c * (cell_w + 1) + cell_w / 2
        centre_y = r * (strip + size + 1) + strip / 2
        draw.text((centre_x, centre_y), str(label), fill=(40, 40, 40), font=font, anchor="mm")
    return np.asarray(picture)


# ----------------------------------------------------------------------------------------------
# Output


def save_png(image: Any, path: str | os.PathLike[str]) -> Path:
    """Write an image as PNG atomically: a temporary file in the same folder, then ``os.replace``.

    A failure leaves neither a partial PNG nor the temporary file behind.

    Args:
        image: (H, W, 3) RGB, (H, W, 4) RGBA or (H, W) grey uint8 array.
        path: destination; its folder must exist.

    Returns:
        The path written.
    """
    from PIL import Image

    image = _as_numpy(image)
    if image.dtype != np.uint8 or not (
        image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (3, 4))
    ):
        raise ValueError(
            f"image must be a uint8 array of shape (H, W, 3), (H, W, 4) or (H, W), "
            f"got {image.dtype} {image.shape}"
        )
    path = Path(path)
    with atomic_path(path, suffix=".tmp") as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    return path
