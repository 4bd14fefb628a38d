"""Projection of generated charts onto their symmetry group (paper appendix; docs/charts.md).

A chart samples a function on the 4-cover of the surface, so it must be invariant under the
cover's deck group: C4 for sphere charts, the reflections k -> (-k) mod n for disk charts (see
:mod:`rank3dgan.charts.symmetry`, which this layer reuses). The reference takes the element-wise
max over the orbit; the orbit mean is the linear (orthogonal) projection. Both are exactly
invariant and idempotent.

Both reduce as (o_0 op o_g) op (o_h op o_gh) over pairs of orbit images that every group
element either keeps or swaps, so float rounding cannot break the invariance of the mean: the
output is *bitwise* invariant.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from rank3dgan.charts.symmetry import KINDS, SPHERE, orbit, rotate_sphere

REDUCTIONS = ("max", "mean")


class SymmetryProjection(nn.Module):
    """Orbit reduction onto the charts invariant under the chart kind's group.

    Args:
        kind: ``"sphere"`` (C4 about pixel 0) or ``"disk"`` (reflections about pixel 0).
        reduce: ``"max"`` (reference) or ``"mean"`` (linear projection).
    """

    def __init__(self, kind: str = "sphere", reduce: str = "max") -> None:
        super().__init__()
        if kind not in KINDS:
            raise ValueError(f"unknown chart kind {kind!r}; expected one of {KINDS}")
        if reduce not in REDUCTIONS:
            raise ValueError(f"unknown orbit reduction {reduce!r}; expected one of {REDUCTIONS}")
        self.kind = kind
        self.reduce = reduce

    def forward(self, charts: Tensor) -> Tensor:
        """Project charts.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n); any leading axes work.

        Returns:
            Invariant charts of the same shape.
        """
        o = orbit_images(charts, self.kind)
        # Sphere orbit [x, Rx, R^2x, R^3x]: R maps {0, 2} <-> {1, 3}. Disk orbit [x, c, r, rc]:
        # both reflections map {x, rc} <-> {c, r}. Each pair is kept or swapped as a whole.
        (a, b), (c, d) = ((0, 2), (1, 3)) if self.kind == SPHERE else ((0, 3), (1, 2))
        if self.reduce == "max":
            return torch.maximum(torch.maximum(o[a], o[b]), torch.maximum(o[c], o[d]))
        return ((o[a] + o[b]) + (o[c] + o[d])) * 0.25

    def extra_repr(self) -> str:
        return f"kind={self.kind!r}, reduce={self.reduce!r}"


def orbit_images(charts: Tensor, kind: str) -> list[Tensor]:
    """The 4 orbit images in the order of :func:`rank3dgan.charts.symmetry.orbit`.

    Sphere images are chained quarter turns of contiguous tensors, which is about twice as
    fast as ``orbit`` (it turns x by 1, 2 and 3 quarter turns from scratch).

    Args:
        charts: shape (..., n, n).
        kind: ``"sphere"`` or ``"disk"``.

    Returns:
        4 tensors of shape (..., n, n); the first is ``charts``.
    """
    if kind != SPHERE:
        return orbit(charts, kind)
    images = [charts]
    for _ in range(3):
        images.append(rotate_sphere(images[-1], 1).contiguous())
    return images
