"""Per-chart normalisation of multi-chart tensors and its inverse (docs/training.md).

:class:`ChartNormalizer` holds a training set's statistics in one of two modes; training fits
it, and checkpoints store it so the trained model normalises real meshes and maps G's charts
back to metres the same way. Both modes are affine with an exact inverse, so generated meshes
come back metric.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

STAT_EPS = 1e-8
"""Floor for a chart's std (a flat chart would divide by zero)."""
MODES = ("dataset", "residual")


@dataclass
class ChartNormalizer:
    """Chart normalisation and its inverse (docs/training.md).

    "dataset": x = (c - mean_kc) / std_k with training-set statistics. "residual":
    x = (c - mean chart) / std_k, the mean chart taken pixel by pixel over the training set
    and std_k the per-chart std of what is left, so x is each mesh's deviation from the
    average mesh (the between-mesh variation the rank head must see is O(1) instead of a few
    per cent of the chart's extent).
    """

    mode: str
    """"dataset" or "residual"."""
    mean: Tensor
    """Per chart and channel mean, shape (K, 3), or the mean chart, shape (K, 3, n, n), for
    "residual"."""
    std: Tensor
    """Per chart std, shape (K,)."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"chart normalisation must be one of {MODES}, got {self.mode!r}")

    @classmethod
    def fit(
        cls, charts: Tensor, mode: str, chunk: int = 256, target_std: float = 1.0
    ) -> ChartNormalizer:
        """Statistics of raw training charts.

        Args:
            charts: raw charts (N, K, 3, n, n), or any object whose slices ``charts[a:b]``
                give such tensors (training uses :meth:`fit_meshes`, which makes no charts).
            mode: "dataset" or "residual".
            chunk: meshes per pass (float64 accumulation).
            target_std: std of the normalised charts over the training set: ``std`` is the
                data's per-chart std divided by it.
        """
        if mode not in MODES:
            raise ValueError(f"chart normalisation must be one of {MODES}, got {mode!r}")
        n_total = len(charts)
        if n_total == 0:
            raise ValueError("no charts to fit the normalisation statistics on")
        sums = None
        for a in range(0, n_total, chunk):
            c = charts[a : a + chunk].double()  # (b, K, 3, n, n)
            part = c.sum(0) if mode == "residual" else c.mean(dim=(-1, -2)).sum(0)
            sums = part if sums is None else sums + part  # (K, 3, n, n) or (K, 3)
        mean = sums / n_total
        planes = mean if mode == "residual" else mean[:, :, None, None]
        sq = None
        for a in range(0, n_total, chunk):
            d = charts[a : a + chunk].double() - planes
            part = (d**2).mean(dim=(-1, -2, -3)).sum(0)  # (K,)
            sq = part if sq is None else sq + part
        std = torch.sqrt(sq / n_total).clamp_min(STAT_EPS) / target_std
        return cls(mode, mean.float(), std.float())

    @classmethod
    def fit_meshes(
        cls,
        sampling: Tensor,
        verts: Tensor,
        rows: Tensor,
        size: int,
        mode: str,
        chunk: int = 256,
        target_std: float = 1.0,
    ) -> ChartNormalizer:
        """:meth:`fit` of the charts ``W @ verts`` of meshes in correspondence, in one pass and
        without the chart-shaped copies: W is linear, so the mean chart is W applied to the
        mean mesh, and each chart's squared deviations are summed in the sampling's own
        (K n², B, 3) layout. The same statistics as :meth:`fit` (to float32 rounding), about
        5x faster.

        Args:
            sampling: W, sparse (K n², V), on the device the statistics are computed on.
            verts: meshes, shape (M, V, 3) float32 (any device).
            rows: (N,) indices of the meshes to fit on (the training meshes).
            size: chart size n.
            mode: "dataset" or "residual".
            chunk: meshes per sparse product.
            target_std: as :meth:`fit`.
        """
        if mode not in MODES:
            raise ValueError(f"chart normalisation must be one of {MODES}, got {mode!r}")
        n_total = len(rows)
        if n_total == 0:
            raise ValueError("no charts to fit the normalisation statistics on")
        device = sampling.device
        k, v = sampling.shape[0] // (size * size), sampling.shape[1]
        total = torch.zeros(v, 3, dtype=torch.float64)
        for a in range(0, n_total, chunk):
            total += verts[rows[a : a + chunk]].double().sum(0).cpu()
        mean_chart = torch.sparse.mm(sampling, (total / n_total).float().to(device))  # (K n², 3)
        mean_chart = mean_chart.reshape(k, size * size, 1, 3)
        planes = mean_chart if mode == "residual" else mean_chart.mean(1, keepdim=True)
        sq = torch.zeros(k, dtype=torch.float64, device=device)
        for a in range(0, n_total, chunk):
            x = verts[rows[a : a + chunk]].to(device)  # (b, V, 3)
            b = len(x)
            out = torch.sparse.mm(sampling, x.permute(1, 0, 2).reshape(v, b * 3))
            d = out.reshape(k, size * size, b, 3) - planes
            sq += (d * d).sum(dim=(1, 2, 3)).double()
        std = torch.sqrt(sq.cpu() / (n_total * 3 * size * size)).clamp_min(STAT_EPS) / target_std
        mean = mean_chart.reshape(k, size, size, 3).permute(0, 3, 1, 2)  # (K, 3, n, n)
        mean = mean if mode == "residual" else planes.reshape(k, 3)
        return cls(mode, mean.contiguous().float().cpu(), std.float())

    def to(self, device: torch.device | str) -> ChartNormalizer:
        return ChartNormalizer(self.mode, self.mean.to(device), self.std.to(device))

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

    def normalize(self, charts: Tensor) -> Tensor:
        """Raw charts (B, K, 3, n, n) in metres -> normalised charts (B, K, 3, n, n)."""
        return (charts - self.mean_planes) / self.std[:, None, None, None]

    def denormalize(self, charts: Tensor) -> Tensor:
        """Normalised charts (B, K, 3, n, n) -> raw charts in metres."""
        return charts * self.std[:, None, None, None] + self.mean_planes

    def state(self) -> dict:
        """Checkpoint form (tensors and strings only)."""
        return {"mode": self.mode, "mean": self.mean.cpu(), "std": self.std.cpu()}

    @classmethod
    def from_state(cls, state: dict) -> ChartNormalizer:
        """The normaliser a checkpoint stores (a stored ``global_scale``, always off outside
        the retired per-mesh mode, is ignored)."""
        return cls(state["mode"], state["mean"], state["std"])
