"""Least-squares recovery of chart scales and translations from shared landmarks.

Generated (or normalised) charts each live in their own frame ``x -> s_k x + t_k``. Landmarks
shared by two charts must coincide in 3-D: ``s_k X_k[p] + t_k = s_m X_m[p'] + t_m``. With one
chart's (s, t) fixed, a rigid structure (:meth:`ChartStructure.rigidity_rank`) determines all
others by least squares (the reference's ``align_charts_ST``, DESIGN.md §2).
"""

from __future__ import annotations

import numpy as np

from rank3dgan.charts.structure import ChartStructure


def fit_scale_translation(
    charts: np.ndarray,
    structure: ChartStructure,
    fixed: int = 0,
    fixed_scale: float = 1.0,
    fixed_shift: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-chart (s_k, t_k) making shared landmarks coincide.

    Args:
        charts: shape (K, 3, n, n).
        structure: the charts' structure.
        fixed: index of the chart whose frame is given.
        fixed_scale: that chart's scale.
        fixed_shift: that chart's translation, shape (3,) (default 0).

    Returns:
        ``(scale, shift)``: shapes (K,) and (K, 3); aligned charts are
        ``scale[:, None, None, None] * charts + shift[:, :, None, None]``.
    """
    k_total, _, n, _ = charts.shape
    fixed_shift = np.zeros(3) if fixed_shift is None else np.asarray(fixed_shift, dtype=float)
    first, second = structure.landmark_pairs(n)
    q = len(first)
    x1 = charts[first[:, 0], :, first[:, 1], first[:, 2]].astype(np.float64)  # (Q, 3)
    x2 = charts[second[:, 0], :, second[:, 1], second[:, 2]].astype(np.float64)
    matrix = np.zeros((q, 3, 4 * k_total))
    eq = np.arange(q)
    for d in range(3):
        np.add.at(matrix[:, d], (eq, first[:, 0]), x1[:, d])
        np.add.at(matrix[:, d], (eq, second[:, 0]), -x2[:, d])
        np.add.at(matrix[:, d], (eq, k_total + 3 * first[:, 0] + d), 1.0)
        np.add.at(matrix[:, d], (eq, k_total + 3 * second[:, 0] + d), -1.0)
    matrix = matrix.reshape(3 * q, 4 * k_total)
    known = np.zeros(4 * k_total, dtype=bool)
    known[[fixed, k_total + 3 * fixed, k_total + 3 * fixed + 1, k_total + 3 * fixed + 2]] = True
    values = np.zeros(4 * k_total)
    values[fixed] = fixed_scale
    values[k_total + 3 * fixed : k_total + 3 * fixed + 3] = fixed_shift
    rhs = -matrix[:, known] @ values[known]
    solution, *_ = np.linalg.lstsq(matrix[:, ~known], rhs, rcond=None)
    values[~known] = solution
    return values[:k_total], values[k_total:].reshape(k_total, 3)


def apply_scale_translation(charts: np.ndarray, scale: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``scale_k * chart_k + shift_k`` for every chart; charts (K, 3, n, n) -> same shape."""
    return scale[:, None, None, None] * charts + shift[:, :, None, None]
