"""Attribute sampling as in the paper's appendix (§ data preparation).

A ranked attribute is drawn from the low end [0, 0.3] or the high end [0.7, 1] of its range
(probability ½ each, independently per attribute); every other parameter is drawn from its own
"free" range. Comparisons are then made between opposite ends.
"""

from __future__ import annotations

import numpy as np

LOW_END = (0.0, 0.3)
HIGH_END = (0.7, 1.0)


def sample_ends(rng: np.random.Generator, n: int, n_attributes: int) -> np.ndarray:
    """Which end each ranked attribute of each mesh comes from.

    Returns:
        (N, A) int8, +1 (high) or −1 (low), each with probability ½.
    """
    return np.where(rng.random((n, n_attributes)) < 0.5, -1, 1).astype(np.int8)


def sample_at_ends(rng: np.random.Generator, ends: np.ndarray) -> np.ndarray:
    """Unit-range values at the given ends.

    Args:
        ends: (N, A) int8 from `sample_ends`.

    Returns:
        (N, A) float64 in [0, 0.3] where ends = −1 and in [0.7, 1] where ends = +1.
    """
    u = rng.random(ends.shape)
    low = LOW_END[0] + u * (LOW_END[1] - LOW_END[0])
    high = HIGH_END[0] + u * (HIGH_END[1] - HIGH_END[0])
    return np.where(ends > 0, high, low)


def scale(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map unit values t to [lo, hi]."""
    return lo + t * (hi - lo)
