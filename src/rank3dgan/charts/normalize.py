"""Per-chart normalisation of multi-chart tensors and its inverse (docs/training.md).

Reference scheme: subtract each channel's spatial mean, divide the chart by the std of its
3 n^2 values. The free functions are the core: they take numpy arrays or torch tensors, with
each chart's own statistics or given ones. :class:`ChartNormalizer` holds a training set's
statistics in one of three modes; training fits it, and checkpoints store it so the trained
model normalises real meshes and maps G's charts back to metres the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

STAT_EPS = 1e-8
"""Floor for a chart's std (a flat chart would divide by zero)."""


def _population_std(centred: Any) -> Any:
    """Std over each chart's 3 n^2 values (no Bessel correction): (..., K, 3, n, n) -> (..., K)."""
    if isinstance(centred, np.ndarray):
        return centred.std(axis=(-1, -2, -3))
    return centred.std(dim=(-1, -2, -3), correction=0)


def chart_statistics(charts: Any, eps: float = STAT_EPS) -> tuple[Any, Any]:
    """Per-chart channel means and std.

    Args:
        charts: shape (..., K, 3, n, n), numpy or torch.
        eps: floor for the std.

    Returns:
        ``(mean, std)``: shapes (..., K, 3) and (..., K), the type of ``charts``.
    """
    mean = charts.mean((-1, -2))  # numpy's axis, torch's dim
    std = _population_std(charts - mean[..., None, None])
    return mean, (np.maximum(std, eps) if isinstance(std, np.ndarray) else std.clamp_min(eps))


def normalize_charts(
    charts: Any, mean: Any | None = None, std: Any | None = None
) -> tuple[Any, Any, Any]:
    """Normalise charts; statistics default to each chart's own.

    Args:
        charts: shape (..., K, 3, n, n), numpy or torch.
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


def denormalize_charts(charts: Any, mean: Any, std: Any) -> Any:
    """Inverse of :func:`normalize_charts`: ``charts * std + mean``.

    Args:
        charts: shape (..., K, 3, n, n), numpy or torch.
        mean: shape (..., K, 3).
        std: shape (..., K).

    Returns:
        Charts of the same shape.
    """
    return charts * std[..., None, None, None] + mean[..., None, None]


@dataclass
class ChartNormalizer:
    """Chart normalisation and its inverse (docs/training.md).

    "dataset": x = (c - mean_kc) / std_k with training-set statistics; the inverse is exact,
    so generated charts come back metric. "residual": x = (c - mean chart) / std_k, the mean
    chart taken pixel by pixel over the training set and std_k the per-chart std of what is
    left, so x is each mesh's deviation from the average mesh (exact inverse, metric, and the
    between-mesh variation the rank head must see is O(1) instead of a few per cent of the
    chart's extent). "per-mesh" (reference): x = (c - own mean) / own std; the inverse uses the
    average statistics, times exp(log_scale) when G predicts a scale.
    """

    mode: str
    """"dataset", "residual" or "per-mesh"."""
    mean: Tensor
    """Per chart and channel mean, shape (K, 3) (average of per-mesh means for "per-mesh"), or
    the mean chart, shape (K, 3, n, n), for "residual"."""
    std: Tensor
    """Per chart std, shape (K,) (average of per-mesh stds for "per-mesh")."""
    global_scale: bool = False
    """Whether normalise returns per-chart log-scales log(own std / std) ("per-mesh" only)."""

    @classmethod
    def fit(
        cls,
        charts: Tensor,
        mode: str,
        global_scale: bool = False,
        chunk: int = 256,
        target_std: float = 1.0,
    ) -> ChartNormalizer:
        """Statistics of raw training charts.

        Args:
            charts: raw charts (N, K, 3, n, n), or any object whose slices ``charts[a:b]``
                give such tensors (e.g. :meth:`ChartData.raw_train`).
            mode: "dataset", "residual" or "per-mesh".
            global_scale: see the field.
            chunk: meshes per pass (float64 accumulation).
            target_std: std of the normalised charts over the training set ("dataset" and
                "residual"): ``std`` is the data's per-chart std divided by it.
        """
        n_total = len(charts)
        if n_total == 0:
            raise ValueError("no charts to fit the normalisation statistics on")
        sums = means = stds = None
        count = 0
        for a in range(0, n_total, chunk):
            c = charts[a : a + chunk].double()  # (b, K, 3, n, n)
            own_mean = c.mean(dim=(-1, -2))  # (b, K, 3)
            if mode == "residual":
                sums = c.sum(0) if sums is None else sums + c.sum(0)  # (K, 3, n, n)
            elif mode == "dataset":
                sums = own_mean.sum(0) if sums is None else sums + own_mean.sum(0)
            else:
                own_std = _population_std(c - own_mean[..., None, None])  # (b, K)
                means = own_mean.sum(0) if means is None else means + own_mean.sum(0)
                stds = own_std.sum(0) if stds is None else stds + own_std.sum(0)
            count += len(c)
        if mode == "per-mesh":
            return cls(mode, (means / count).float(), (stds / count).float(), global_scale)
        mean = sums / count  # (K, 3) or (K, 3, n, n)
        planes = mean if mode == "residual" else mean[:, :, None, None]
        sq = None
        for a in range(0, n_total, chunk):
            d = charts[a : a + chunk].double() - planes
            part = (d**2).mean(dim=(-1, -2, -3)).sum(0)  # (K,)
            sq = part if sq is None else sq + part
        std = torch.sqrt(sq / count).clamp_min(STAT_EPS) / target_std
        return cls(mode, mean.float(), std.float(), False)

    def to(self, device: torch.device | str) -> ChartNormalizer:
        return ChartNormalizer(
            self.mode, self.mean.to(device), self.std.to(device), self.global_scale
        )

    @property
    def mean_planes(self) -> Tensor:
        """The mean as a chart-shaped tensor, (K, 3, 1, 1) or (K, 3, n, n) for "residual"."""
        return self.mean if self.mode == "residual" else self.mean[:, :, None, None]

    @property
    def generator_offset(self) -> Tensor | None:
        """What G's charts need added to be a per-chart affine image of the mesh, which the
        landmark layer assumes: the normalised mean chart (K, 3, n, n) under "residual" (G
        makes deviations from it), None otherwise."""
        if self.mode != "residual":
            return None
        return self.mean / self.std[:, None, None, None]

    def normalize(self, charts: Tensor) -> tuple[Tensor, Tensor | None]:
        """Raw charts (B, K, 3, n, n) in metres -> normalised charts and log-scales (B, K)."""
        if self.mode in ("dataset", "residual"):
            return (charts - self.mean_planes) / self.std[:, None, None, None], None
        x, _, own_std = normalize_charts(charts)  # own_std (B, K)
        log_scale = torch.log(own_std / self.std) if self.global_scale else None
        return x, log_scale

    def denormalize(self, charts: Tensor, log_scale: Tensor | None = None) -> Tensor:
        """Normalised charts (B, K, 3, n, n) (and log-scales (B, K)) -> raw charts in metres."""
        std = self.std.expand(charts.shape[0], -1)  # (B, K)
        if log_scale is not None:
            std = std * torch.exp(log_scale)
        return charts * std[:, :, None, None, None] + self.mean_planes

    def state(self) -> dict:
        """Checkpoint form (tensors and strings only)."""
        return {
            "mode": self.mode,
            "mean": self.mean.cpu(),
            "std": self.std.cpu(),
            "global_scale": self.global_scale,
        }

    @classmethod
    def from_state(cls, state: dict) -> ChartNormalizer:
        return cls(state["mode"], state["mean"], state["std"], bool(state["global_scale"]))
