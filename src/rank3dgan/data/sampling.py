"""Attribute sampling as in the paper's appendix (§ data preparation).

A ranked attribute is drawn from the low end [0, 0.3] or the high end [0.7, 1] of its range
(probability ½ each, independently per attribute); every other parameter is drawn from its own
"free" range. Comparisons are then made between opposite ends.

With ``spread="range"`` (``prepare --spread range``) a ranked attribute is drawn uniformly over
its whole range instead, so the data have meshes in the middle of every slider; a mesh's "end"
is then the half of the range it lies in (pairs from opposite halves, or over the range with
``--pair-gap``).
"""

from __future__ import annotations

import numpy as np

from rank3dgan.data.errors import SourceError

LOW_END = (0.0, 0.3)
HIGH_END = (0.7, 1.0)
SPREADS = ("ends", "range")
"""How a ranked attribute is spread: the paper's two ends, or uniformly over its range."""


def check_spread(spread: str, source: str) -> None:
    """Raise a `SourceError` naming the choices when ``spread`` is not one of `SPREADS`."""
    if spread not in SPREADS:
        raise SourceError(
            f"source {source}: unknown spread {spread!r}; choose one of {', '.join(SPREADS)}"
        )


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


def sample_ranked(rng: np.random.Generator, ends: np.ndarray, spread: str) -> np.ndarray:
    """Unit-range values of the ranked attributes.

    Args:
        ends: (N, A) int8 from `sample_ends` (only read where ``spread`` is ``"ends"``).
        spread: ``"ends"`` (`sample_at_ends`) or ``"range"`` (uniform over [0, 1]).

    Returns:
        (N, A) float64 in [0, 1].
    """
    if spread == "ends":
        return sample_at_ends(rng, ends)
    return rng.random(ends.shape)


def halves(t: np.ndarray) -> np.ndarray:
    """The "end" of unit-range values spread over the whole range: the half each lies in.

    Args:
        t: (N, A) values in [0, 1].

    Returns:
        (N, A) int8, +1 where t >= 0.5, else −1.
    """
    return np.where(t >= 0.5, 1, -1).astype(np.int8)


def scale(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map unit values t to [lo, hi]."""
    return lo + t * (hi - lo)
