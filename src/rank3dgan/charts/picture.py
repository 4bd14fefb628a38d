"""A picture of multi-chart tensors: the xyz of every chart pixel shown as false colour.

Each coordinate is min-max normalised over all charts together (so the charts of one mesh share one
colour scale) and mapped x -> red, y -> green, z -> blue. Charts are tiled in a grid with 1-pixel
white separators and enlarged by nearest neighbour so that even 32 x 32 charts are easy to look at.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from rank3dgan.atomic import atomic_path

MIN_TILE_PIXELS = 96
"""Default enlargement makes every chart at least this many pixels on a side."""


def _check_charts(charts: Any) -> np.ndarray:
    if hasattr(charts, "detach"):  # torch tensor, possibly on a GPU
        charts = charts.detach().cpu().numpy()
    charts = np.asarray(charts)
    if charts.ndim == 3:
        charts = charts[None]
    if charts.ndim != 4 or charts.shape[1] != 3 or charts.shape[0] == 0 or 0 in charts.shape[2:]:
        raise ValueError(f"charts must have shape (K, 3, n, n) (xyz per pixel), got {charts.shape}")
    if not np.issubdtype(charts.dtype, np.number):
        raise ValueError(f"charts must be numeric, got dtype {charts.dtype}")
    return charts.astype(np.float64)


def chart_picture(
    charts: Any,
    cols: int | None = None,
    scale: int | None = None,
    separator: int = 1,
    per_chart: bool = False,
) -> np.ndarray:
    """False-colour picture of charts tiled in a grid.

    Args:
        charts: (K, 3, n, n) xyz of every chart pixel (numpy array or torch tensor); a single
            (3, n, n) chart is accepted too. NaN or infinite pixels are drawn black.
        cols: charts per grid row; ``None`` picks ``ceil(sqrt(K))``.
        scale: nearest-neighbour enlargement per axis; ``None`` picks the smallest integer making
            each chart at least ``MIN_TILE_PIXELS`` on a side.
        separator: width in pixels of the white lines between charts.
        per_chart: scale each chart's channels to its own range (small parts such as hands
            stay readable) instead of one range over all charts.

    Returns:
        (rows * n * scale + (rows - 1) * separator, cols * n * scale + (cols - 1) * separator, 3)
        uint8 RGB image, with ``rows = ceil(K / cols)``; grid cells without a chart are white.
    """
    charts = _check_charts(charts)
    count, _, height, width = charts.shape
    if cols is None:
        cols = int(np.ceil(np.sqrt(count)))
    if scale is None:
        scale = max(1, -(-MIN_TILE_PIXELS // min(height, width)))
    if cols < 1 or scale < 1 or separator < 0:
        raise ValueError(
            f"cols and scale must be >= 1 and separator >= 0, got {cols}, {scale}, {separator}"
        )
    rows = -(-count // cols)

    finite = np.isfinite(charts).all(axis=1)  # (K, n, n)
    colour = np.zeros((count, height, width, 3))
    groups = [slice(k, k + 1) for k in range(count)] if per_chart else [slice(0, count)]
    for group in groups:
        for channel in range(3):
            values = charts[group, channel]  # (k, n, n)
            good = values[finite[group]]
            low, high = (good.min(), good.max()) if good.size else (0.0, 0.0)
            span = high - low
            # A constant coordinate is drawn mid-grey rather than divided by zero.
            normalised = (values - low) / span if span > 0 else np.full_like(values, 0.5)
            colour[group, ..., channel] = np.where(finite[group], normalised, 0.0)
    tiles = np.round(np.clip(colour, 0.0, 1.0) * 255.0).astype(np.uint8)  # (K, n, n, 3)
    tiles = tiles.repeat(scale, axis=1).repeat(scale, axis=2)  # (K, n*s, n*s, 3)

    tile_h, tile_w = height * scale, width * scale
    image = np.full(
        (rows * tile_h + (rows - 1) * separator, cols * tile_w + (cols - 1) * separator, 3),
        255,
        dtype=np.uint8,
    )
    for index in range(count):  # K is a handful of charts; each copy is one block
        r, c = divmod(index, cols)
        top, left = r * (tile_h + separator), c * (tile_w + separator)
        image[top : top + tile_h, left : left + tile_w] = tiles[index]
    return image


def save_chart_png(
    charts: Any,
    path: str | os.PathLike[str],
    cols: int | None = None,
    scale: int | None = None,
    per_chart: bool = False,
) -> Path:
    """Write ``chart_picture(charts)`` as PNG atomically (temporary file, then ``os.replace``).

    Args:
        charts: (K, 3, n, n) chart tensor.
        path: destination; its folder must exist.
        cols: charts per grid row (see ``chart_picture``).
        scale: enlargement (see ``chart_picture``).
        per_chart: colour range per chart (see ``chart_picture``).

    Returns:
        The path written.
    """
    from PIL import Image

    image = chart_picture(charts, cols=cols, scale=scale, per_chart=per_chart)
    path = Path(path)
    with atomic_path(path, suffix=".tmp") as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    return path
