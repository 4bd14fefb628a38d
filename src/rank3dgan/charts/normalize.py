"""Per-chart normalisation of multi-chart tensors and its inverse (DESIGN.md §2, §4).

Reference scheme: subtract each channel's spatial mean, divide the chart by the std of its
3 n^2 values. The statistics can be the chart's own (per mesh) or dataset-level ones passed in.
"""

from __future__ import annotations

import numpy as np


def chart_statistics(charts: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Per-chart channel means and std.

    Args:
        charts: shape (..., K, 3, n, n).
        eps: floor for the std.

    Returns:
        ``(mean, std)``: shapes (..., K, 3) and (..., K).
    """
    mean = charts.mean(axis=(-1, -2))
    std = (charts - mean[..., None, None]).std(axis=(-1, -2, -3))
    return mean, np.maximum(std, eps)


def normalize_charts(
    charts: np.ndarray, mean: np.ndarray | None = None, std: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalise charts; statistics default to each chart's own.

    Args:
        charts: shape (..., K, 3, n, n).
        mean: shape broadcastable to (..., K, 3), or None.
        std: shape broadcastable to (..., K), or None.

    Returns:
        ``(normalised, mean, std)``.
    """
    if mean is None or std is None:
        own_mean, own_std = chart_statistics(charts)
        mean = own_mean if mean is None else mean
        std = own_std if std is None else std
    out = (charts - mean[..., None, None]) / std[..., None, None, None]
    return out, mean, std


def denormalize_charts(charts: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalize_charts`: ``charts * std + mean``.

    Args:
        charts: shape (..., K, 3, n, n).
        mean: shape (..., K, 3).
        std: shape (..., K).

    Returns:
        Charts of the same shape.
    """
    return charts * std[..., None, None, None] + mean[..., None, None]
