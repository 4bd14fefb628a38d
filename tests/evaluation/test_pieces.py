"""The one-piece share agrees with a slow flood fill on random grids and reads planted shapes."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from rank3dgan.evaluation.pieces import largest_part_share, one_piece_fraction
from rank3dgan.evaluation.registry import EvaluationError


def slow_share(grid: np.ndarray) -> float:
    """Breadth-first flood fill over face neighbours, one cell at a time."""
    seen = np.zeros_like(grid, dtype=bool)
    sizes = []
    for start in zip(*np.nonzero(grid), strict=True):
        if seen[start]:
            continue
        seen[start], queue, size = True, deque([start]), 0
        while queue:
            cell = queue.popleft()
            size += 1
            for axis in range(3):
                for step in (-1, 1):
                    n = list(cell)
                    n[axis] += step
                    n = tuple(n)
                    if all(0 <= n[k] < grid.shape[k] for k in range(3)) and grid[n] and not seen[n]:
                        seen[n] = True
                        queue.append(n)
        sizes.append(size)
    return max(sizes) / sum(sizes) if sizes else 0.0


def test_matches_a_slow_flood_fill():
    rng = np.random.default_rng(0)
    grids = rng.random((6, 7, 7, 7)) < np.linspace(0.2, 0.45, 6)[:, None, None, None]
    fast = largest_part_share(grids)
    np.testing.assert_allclose(fast, [slow_share(g) for g in grids])


def test_planted_shapes():
    grid = np.zeros((3, 10, 10, 10))
    grid[0, 1:4, 1:4, 1:4] = 0.9  # 27 cells
    grid[0, 6:9, 6:9, 6:9] = 0.8  # 27 more, apart: half and half
    grid[1, 1:9, 1:9, 1:9] = 1.0  # 512 cells
    grid[1, 0, 0, 0] = 1.0  # touches the block only at a corner: a part of its own
    shares = largest_part_share(grid)
    assert shares[0] == pytest.approx(0.5)
    assert shares[1] == pytest.approx(512 / 513)
    assert shares[2] == 0.0  # empty
    assert one_piece_fraction(shares) == pytest.approx(1 / 3)
    with pytest.raises(EvaluationError, match="R, R, R"):
        largest_part_share(grid[0])
