"""How much of a voxel shape is one piece (a fairness check of the voxel
baseline): the share of the occupied cells that the largest face-connected part holds.

A voxel GAN that makes scattered fragments is no fair comparison; a reader can see from
``one_piece_fraction`` how many of its samples are one body (largest part >= 90% of the
occupied volume), next to the same figure for real meshes voxelised on the same grid.
"""

from __future__ import annotations

import numpy as np

from rank3dgan.evaluation.registry import EvaluationError


def largest_part_share(occupancy: np.ndarray, level: float = 0.5) -> np.ndarray:
    """Share of the occupied cells in the largest 6-connected part, per grid.

    Args:
        occupancy: (B, R, R, R) occupancy (bool, or probabilities thresholded at ``level``).
        level: the occupancy threshold for non-boolean grids.

    Returns:
        (B,) in [0, 1]; 0 for an empty grid.
    """
    from scipy import ndimage

    grids = np.asarray(occupancy)
    if grids.ndim != 4:
        raise EvaluationError(f"occupancy must be (B, R, R, R), got {grids.shape}")
    filled = grids if grids.dtype == bool else grids > level
    out = np.zeros(len(filled))
    for b, grid in enumerate(filled):
        labels, count = ndimage.label(grid)  # 6-connectivity (faces) by default in 3-D
        if count:
            sizes = np.bincount(labels.ravel())[1:]
            out[b] = sizes.max() / sizes.sum()
    return out


def one_piece_fraction(shares: np.ndarray, threshold: float = 0.9) -> float:
    """Fraction of shapes whose largest part holds at least ``threshold`` of the volume."""
    s = np.asarray(shares, dtype=np.float64)
    if s.ndim != 1 or len(s) == 0:
        raise EvaluationError(f"shares must be a non-empty (B,) array, got {s.shape}")
    return float((s >= threshold).mean())
