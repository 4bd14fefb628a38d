"""Symmetry groups of multi-chart tensors on the n x n torus grid (docs/charts.md).

A chart samples a function on the flat torus C / 4Z[i] that is invariant under the cover's group:

* sphere charts (orbifold type I, (4,4,2)): the rotation by 90 degrees about a cone,
  ``R(i, j) = ((-j) mod n, i)`` on pixel indices, generating C4;
* disk charts (reflection cover of the square): the reflections ``k -> (-k) mod n`` of the row
  axis and of the column axis, generating Z2 x Z2.

Note the reflection is ``(-k) mod n`` (it fixes pixels 0 and n/2), **not** ``torch.flip``
(``k -> n - 1 - k``), which the reference face code used by mistake.

Every function works on numpy arrays and torch tensors of shape ``(..., n, n)`` (the last two
axes are rows = y and columns = x) and returns the same type.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rank3dgan.geometry.kinds import DISK, KINDS, SPHERE

__all__ = ["DISK", "KINDS", "SPHERE", "orbit", "reflect_disk", "rotate_sphere", "symmetrize"]


def _negated_index(n: int, like: Any) -> Any:
    """Index array ``(-k) mod n`` for k = 0..n-1, on the same library/device as ``like``."""
    index = (-np.arange(n)) % n
    if isinstance(like, np.ndarray):
        return index
    import torch

    return torch.as_tensor(index, device=like.device)


def _take(x: Any, index: Any, axis: int) -> Any:
    if isinstance(x, np.ndarray):
        return np.take(x, index, axis=axis)
    return x.index_select(axis % x.dim(), index)


def _swap_last(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return np.swapaxes(x, -1, -2)
    return x.transpose(-1, -2)


def _check_square(x: Any) -> int:
    if x.shape[-1] != x.shape[-2]:
        raise ValueError(
            f"charts must be square in their last two axes, got shape {tuple(x.shape)}"
        )
    return int(x.shape[-1])


def rotate_sphere(x: Any, k: int = 1) -> Any:
    """Apply the C4 generator ``k`` times: ``y[..., i, j] = x[..., (-j) mod n, i]``.

    Args:
        x: charts, shape (..., n, n).
        k: number of quarter turns (any integer; taken mod 4).

    Returns:
        Rotated charts, shape (..., n, n), same type as ``x``.
    """
    n = _check_square(x)
    neg = _negated_index(n, x)
    for _ in range(k % 4):
        x = _take(_swap_last(x), neg, -1)
    return x


def reflect_disk(x: Any, rows: bool, cols: bool) -> Any:
    """Apply the reflections ``k -> (-k) mod n`` to the row and/or column axis.

    Args:
        x: charts, shape (..., n, n).
        rows: reflect the row (y) axis.
        cols: reflect the column (x) axis.

    Returns:
        Reflected charts, shape (..., n, n), same type as ``x``.
    """
    n = _check_square(x)
    neg = _negated_index(n, x)
    if rows:
        x = _take(x, neg, -2)
    if cols:
        x = _take(x, neg, -1)
    return x


def orbit(x: Any, kind: str) -> list[Any]:
    """All images of ``x`` under the chart kind's symmetry group (4 elements for both kinds).

    Args:
        x: charts, shape (..., n, n).
        kind: ``"sphere"`` (C4) or ``"disk"`` (Z2 x Z2).

    Returns:
        List of 4 arrays of shape (..., n, n); the first is ``x`` itself.
    """
    if kind == SPHERE:
        return [rotate_sphere(x, k) for k in range(4)]
    if kind == DISK:
        return [reflect_disk(x, r, c) for r in (False, True) for c in (False, True)]
    raise ValueError(f"unknown chart kind {kind!r}; expected one of {KINDS}")


def symmetrize(x: Any, kind: str, reduce: str = "mean") -> Any:
    """Project charts onto the group-invariant ones by an orbit reduction.

    ``"mean"`` is the linear (orthogonal) projection; ``"max"`` is the reference's element-wise
    orbit max. Both are exactly invariant and idempotent.

    Args:
        x: charts, shape (..., n, n).
        kind: ``"sphere"`` or ``"disk"``.
        reduce: ``"mean"`` or ``"max"``.

    Returns:
        Invariant charts, shape (..., n, n).
    """
    images = orbit(x, kind)
    if isinstance(x, np.ndarray):
        stack = np.stack(images)
        if reduce == "mean":
            return stack.mean(axis=0)
        if reduce == "max":
            return stack.max(axis=0)
    else:
        import torch

        stack = torch.stack(images)
        if reduce == "mean":
            return stack.mean(dim=0)
        if reduce == "max":
            return stack.amax(dim=0)
    raise ValueError(f"unknown orbit reduction {reduce!r}; expected 'mean' or 'max'")
