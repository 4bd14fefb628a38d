"""Training data: dataset vertices -> charts through W on the training device, normalisation,
batches of meshes and ranked pairs (DESIGN.md §3-§5). No chart files are ever written.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from rank3dgan.charts.multichart import ChartOperators, build_chart_operators
from rank3dgan.data.dataset import Dataset
from rank3dgan.data.pairs import HOLDOUT, TRAIN
from rank3dgan.geometry.torch_ops import sample_charts, to_torch_sparse
from rank3dgan.training.config import TrainingError

STAT_EPS = 1e-8


@dataclass
class ChartNormalizer:
    """Chart normalisation and its inverse (DESIGN.md §4).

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
            raise TrainingError("the dataset has no training meshes")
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
                own_std = (c - own_mean[..., None, None]).std(dim=(-1, -2, -3), correction=0)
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
        own_mean = charts.mean(dim=(-1, -2), keepdim=True)  # (B, K, 3, 1, 1)
        centred = charts - own_mean
        own_std = centred.std(dim=(-1, -2, -3), correction=0).clamp_min(STAT_EPS)  # (B, K)
        x = centred / own_std[:, :, None, None, None]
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


class ChartData:
    """A dataset's meshes and pairs as normalised chart batches on the training device.

    Args:
        dataset: the loaded dataset.
        attributes: ranked attribute names (a subset of the dataset's, in this order).
        chart_size: n.
        device: training device.
        operators: prebuilt operators (else built from the dataset's template).
    """

    def __init__(
        self,
        dataset: Dataset,
        attributes: tuple[str, ...],
        chart_size: int,
        device: torch.device,
        operators: ChartOperators | None = None,
    ) -> None:
        self.dataset = dataset
        self.device = device
        self.chart_size = chart_size
        self.operators = operators or build_chart_operators(
            dataset.template_verts, dataset.faces, dataset.structure, chart_size
        )
        self.sampling = to_torch_sparse(self.operators.sampling, device)  # W (K n^2, V)
        self.lift = to_torch_sparse(self.operators.lift_generated, device)  # L (V, K n^2)
        # (N, V, 3) float32 in host memory; batches are gathered here and moved to the device.
        self.verts = torch.from_numpy(np.array(dataset.verts, dtype=np.float32))
        self.train_meshes = torch.from_numpy(np.flatnonzero(dataset.mesh_split == TRAIN))
        columns = [dataset.attribute_names.index(a) for a in attributes]
        self.train_pairs = self._pairs(TRAIN, columns)
        self.holdout_pairs = self._pairs(HOLDOUT, columns)
        if attributes and len(self.train_pairs[0]) == 0:
            raise TrainingError(
                f"{dataset.path}: no training pairs compare {list(attributes)}; prepare the "
                "dataset with pairs on these attributes"
            )

    def _pairs(self, split: int, columns: list[int]) -> tuple[Tensor, Tensor, Tensor]:
        p = self.dataset.pairs
        labels = p.labels[:, columns]  # (P, A)
        keep = (p.split == split) & (labels != -1).any(axis=1) if columns else p.split < 0
        return (
            torch.from_numpy(p.i[keep].astype(np.int64)),
            torch.from_numpy(p.j[keep].astype(np.int64)),
            torch.from_numpy(labels[keep].astype(np.int64)),
        )

    def raw(self, index: Tensor) -> Tensor:
        """Raw charts of meshes ``index`` (B,), shape (B, K, 3, n, n) on the device."""
        verts = self.verts[index.cpu()].to(self.device, non_blocking=True)  # (B, V, 3)
        return sample_charts(self.sampling, verts, self.chart_size)

    def raw_train(self) -> _RawTrain:
        """Sliceable view of the training meshes' raw charts (for normaliser fitting)."""
        return _RawTrain(self)

    def sample_meshes(self, count: int, generator: torch.Generator) -> Tensor:
        """``count`` training mesh indices, uniformly with replacement."""
        pick = torch.randint(len(self.train_meshes), (count,), generator=generator)
        return self.train_meshes[pick]

    def sample_pairs(self, count: int, generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
        """``count`` training pairs, fresh each batch, each in a random order (labels follow).

        Returns:
            i (P,), j (P,) mesh indices and labels (P, A) in {1, 0, -1}.
        """
        i, j, labels = self.train_pairs
        pick = torch.randint(len(i), (count,), generator=generator)
        i, j, labels = i[pick], j[pick], labels[pick]
        swap = torch.rand(count, generator=generator) < 0.5
        i, j = torch.where(swap, j, i), torch.where(swap, i, j)
        labels = torch.where(swap[:, None] & (labels >= 0), 1 - labels, labels)
        return i, j, labels


class _RawTrain:
    def __init__(self, data: ChartData) -> None:
        self.data = data

    def __len__(self) -> int:
        return len(self.data.train_meshes)

    def __getitem__(self, item: slice) -> Tensor:
        with torch.no_grad():
            return self.data.raw(self.data.train_meshes[item])
