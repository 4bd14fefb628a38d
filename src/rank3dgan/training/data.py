"""Training data: dataset vertices -> charts through W on the training device, normalisation,
batches of meshes and ranked pairs (docs/training.md). No chart files are ever written.

The normaliser itself is :class:`rank3dgan.charts.normalize.ChartNormalizer` (re-exported here).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from rank3dgan.charts.multichart import ChartOperators, template_operators
from rank3dgan.charts.normalize import ChartNormalizer
from rank3dgan.data.dataset import Dataset
from rank3dgan.data.pairs import HOLDOUT, TRAIN
from rank3dgan.geometry.torch_ops import sample_charts, to_torch_sparse
from rank3dgan.training.config import TrainingError

__all__ = ["ChartData", "ChartNormalizer"]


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
        self.operators = operators or template_operators(
            dataset.template_verts, dataset.faces, dataset.structure, chart_size
        )
        self.sampling = to_torch_sparse(self.operators.sampling, device)  # W (K n^2, V)
        self.lift = to_torch_sparse(self.operators.lift_generated, device)  # L (V, K n^2)
        # (N, V, 3) float32 in host memory; batches are gathered here and moved to the device.
        self.verts = torch.from_numpy(np.array(dataset.verts, dtype=np.float32))
        self.train_meshes = torch.from_numpy(np.flatnonzero(dataset.mesh_split == TRAIN))
        if len(self.train_meshes) == 0:
            raise TrainingError(f"{dataset.path}: the dataset has no training meshes")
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
