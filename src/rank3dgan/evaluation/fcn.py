"""The chart FCN behind mean-FID (paper §5, docs/evaluation.md): a fully convolutional network with
circular padding that segments a chart into the template's part labels, trained by the
project (never downloaded). Its penultimate features, averaged over the chart's pixels, are the
per-chart features that mean-FID and KID compare.

Per-pixel labels come from the template through W: a pixel takes the part label of the vertex
with the largest barycentric weight in its row of W. Every mesh of a dataset shares them.

    summary = train_fcn("data/lite", "fcn.pt", steps=400)
    net = load_fcn("fcn.pt")
    features = net.features(charts)  # (B, K, 3, n, n) metres -> (B, K, D)
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import torch
from torch import Tensor, nn

from rank3dgan.atomic import atomic_path
from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.models.layers import PeriodicUpsample2x, circular_conv
from rank3dgan.models.projection import SymmetryProjection

FORMAT = "rank3dgan-fcn"
VERSION = 1


@dataclass(frozen=True)
class FCNConfig:
    """Architecture of the chart FCN (a two-level U-Net on the torus)."""

    widths: tuple[int, int, int] = (8, 16, 32)
    """Channels at n x n, n/2 and n/4 (the chart size must be divisible by 4)."""
    feature_dim: int = 32
    """Channels of the penultimate layer: the size D of the per-chart feature."""
    projection: str = "mean"
    """Orbit reduction of the projection layer on the logits: "mean" or "max"."""


@dataclass(frozen=True)
class FCNTrainConfig:
    """Training of the chart FCN (defaults: a few minutes on 2 CPU cores for the lite body)."""

    steps: int = 400
    """Optimiser steps."""
    meshes_per_step: int = 4
    """Training meshes per step; each gives K charts."""
    lr: float = 5e-3
    """Adam learning rate."""
    seed: int = 0
    """Seeds initialisation and batches."""
    eval_meshes: int = 64
    """Held-out meshes (at most) on which the pixel accuracy is reported."""


def _conv_relu(a: int, b: int) -> list[nn.Module]:
    return [circular_conv(a, b), nn.ReLU()]


class ChartFCN(nn.Module):
    """Segments single charts: (B, 3, n, n) -> logits (B, C, n, n).

    Which chart of the structure the input is enters as a learned per-chart bias after the
    first convolution (constant over the torus, so the network stays translation-equivariant);
    without it the network has to guess the chart from its geometry.

    Args:
        num_classes: C, part labels.
        num_charts: K, charts of the structure.
        kind: chart symmetry, "sphere" or "disk" (the projection layer's group).
        config: architecture.
    """

    def __init__(
        self, num_classes: int, num_charts: int, kind: str, config: FCNConfig = FCNConfig()
    ) -> None:
        super().__init__()
        w0, w1, w2 = config.widths
        self.config = config
        self.num_charts = num_charts
        self.first = circular_conv(3, w0)
        self.chart_bias = nn.Embedding(num_charts, w0)
        nn.init.zeros_(self.chart_bias.weight)
        self.down0 = nn.Sequential(nn.ReLU(), *_conv_relu(w0, w0))
        self.down1 = nn.Sequential(nn.AvgPool2d(2), *_conv_relu(w0, w1), *_conv_relu(w1, w1))
        self.down2 = nn.Sequential(nn.AvgPool2d(2), *_conv_relu(w1, w2), *_conv_relu(w2, w2))
        self.up = PeriodicUpsample2x()
        self.up1 = nn.Sequential(*_conv_relu(w2 + w1, w1))
        # A 1x1 layer at full resolution keeps the CPU cost low; the 3x3 layers below see
        # the context.
        self.up0 = nn.Sequential(circular_conv(w1 + w0, config.feature_dim, 1), nn.ReLU())
        self.head = nn.Conv2d(config.feature_dim, num_classes, 1)
        self.projection = SymmetryProjection(kind, config.projection)

    def penultimate(self, x: Tensor) -> Tensor:
        """Penultimate feature maps: (B K, 3, n, n) (charts of B meshes, chart-major within a
        mesh) -> (B K, D, n, n)."""
        if x.shape[-1] % 4 or x.shape[-1] != x.shape[-2] or x.shape[0] % self.num_charts:
            raise EvaluationError(
                f"the chart FCN needs (B*{self.num_charts}, 3, n, n) square charts with "
                f"n % 4 == 0, got {tuple(x.shape)}"
            )
        chart = torch.arange(self.num_charts, device=x.device).repeat(x.shape[0] // self.num_charts)
        h0 = self.first(x) + self.chart_bias(chart)[:, :, None, None]  # (B K, w0, n, n)
        h0 = self.down0(h0)
        h1 = self.down1(h0)  # (B, w1, n/2, n/2)
        h2 = self.down2(h1)  # (B, w2, n/4, n/4)
        u1 = self.up1(torch.cat((self.up(h2), h1), dim=1))  # (B, w1, n/2, n/2)
        return self.up0(torch.cat((self.up(u1), h0), dim=1))  # (B, D, n, n)

    def forward(self, x: Tensor) -> Tensor:
        """Logits, invariant under the chart group: (B K, 3, n, n) -> (B K, C, n, n)."""
        return self.projection(self.head(self.penultimate(x)))


class ChartFeatureNet(nn.Module):
    """A trained chart FCN with the dataset-level chart statistics it was trained with.

    Charts are normalised as ``(c - mean_kc) / std_k`` (training-set statistics), so the
    features keep each chart's scale (height, girth) instead of discarding it. Features are
    divided by ``feature_scale``, the RMS of the training meshes' features, so FID and KID
    come in units of the real features' spread (the cubic KID kernel would otherwise scale
    with the 6th power of an arbitrary activation size).

    Args:
        fcn: the network.
        mean: per chart and channel mean, shape (K, 3), metres.
        std: per chart std, shape (K,).
        feature_scale: scalar divisor of the features (1 until fitted).
    """

    def __init__(
        self, fcn: ChartFCN, mean: Tensor, std: Tensor, feature_scale: Tensor | None = None
    ) -> None:
        super().__init__()
        self.fcn = fcn
        self.register_buffer("mean", mean.float())
        self.register_buffer("std", std.float())
        scale = torch.ones(()) if feature_scale is None else feature_scale.float().reshape(())
        self.register_buffer("feature_scale", scale)
        self.info: dict = {}

    @property
    def num_charts(self) -> int:
        return int(self.std.shape[0])

    def normalize(self, charts: Tensor) -> Tensor:
        """(B, K, 3, n, n) metres -> (B*K, 3, n, n) network input."""
        if charts.dim() != 5 or charts.shape[1:3] != (self.num_charts, 3):
            raise EvaluationError(
                f"expected charts (B, {self.num_charts}, 3, n, n), got {tuple(charts.shape)}"
            )
        x = (charts - self.mean[:, :, None, None]) / self.std[:, None, None, None]
        return x.reshape(-1, *x.shape[2:])

    @torch.no_grad()
    def features(self, charts: Tensor, batch: int = 64) -> Tensor:
        """Per-chart features: penultimate maps averaged over pixels.

        Args:
            charts: raw charts in metres, shape (B, K, 3, n, n).
            batch: meshes per forward pass.

        Returns:
            Features, shape (B, K, D), float32 on the CPU.
        """
        self.eval()
        device = self.mean.device
        out = []
        for s in range(0, len(charts), batch):
            x = self.normalize(charts[s : s + batch].to(device, torch.float32))
            f = self.fcn.penultimate(x).mean(dim=(-1, -2)) / self.feature_scale  # (b K, D)
            out.append(f.reshape(-1, self.num_charts, f.shape[-1]).cpu())
        return torch.cat(out)

    @torch.no_grad()
    def predict(self, charts: Tensor) -> Tensor:
        """Part label per pixel: (B, K, 3, n, n) -> (B, K, n, n) int64."""
        self.eval()
        logits = self.fcn(self.normalize(charts.to(self.mean.device, torch.float32)))
        return logits.argmax(1).reshape(charts.shape[0], self.num_charts, *charts.shape[-2:])


def chart_pixel_labels(sampling: sp.spmatrix, part_labels: np.ndarray, size: int) -> np.ndarray:
    """Part label of every chart pixel: that of the vertex with the largest weight in W.

    Args:
        sampling: W, sparse (K n^2, V), barycentric weights per row.
        part_labels: (V,) int label per template vertex.
        size: n.

    Returns:
        Labels, shape (K, n, n), int64.
    """
    w = sp.csr_matrix(sampling)
    if w.shape[1] != len(part_labels) or w.shape[0] % (size * size):
        raise EvaluationError(f"W {w.shape} does not fit {len(part_labels)} labels at n = {size}")
    vertex = np.asarray(w.argmax(axis=1)).ravel()  # (K n^2,)
    return np.asarray(part_labels, np.int64)[vertex].reshape(-1, size, size)


def segmentation_scores(predicted: np.ndarray, target: np.ndarray, num_classes: int) -> dict:
    """Pixel accuracy and mean IoU over classes present in either map.

    Args:
        predicted, target: integer label maps of one shape.
    """
    p, t = np.asarray(predicted).ravel(), np.asarray(target).ravel()
    ious = []
    for c in range(num_classes):
        union = ((p == c) | (t == c)).sum()
        if union:
            ious.append(((p == c) & (t == c)).sum() / union)
    return {"pixel_accuracy": float((p == t).mean()), "mean_iou": float(np.mean(ious))}


ChartSampler = Callable[[np.ndarray], Tensor]
"""Mesh indices (B,) -> their charts (B, K, 3, n, n) metres, on the training device."""


@torch.no_grad()
def _chart_statistics(charts_of: ChartSampler, train_ids: np.ndarray) -> tuple[Tensor, Tensor]:
    """Per chart and channel mean (K, 3) and per chart std (K,) of the training charts, float64,
    in two passes of 256 meshes (the std about the finished mean)."""
    mean, sq, count = 0.0, 0.0, 0
    for s in range(0, len(train_ids), 256):
        c = charts_of(train_ids[s : s + 256]).double()
        mean = mean + c.mean(dim=(-1, -2)).sum(0)  # (K, 3)
        count += len(c)
    mean = mean / count
    for s in range(0, len(train_ids), 256):
        c = charts_of(train_ids[s : s + 256]).double() - mean[:, :, None, None]
        sq = sq + (c**2).mean(dim=(-1, -2, -3)).sum(0)  # (K,)
    return mean, torch.sqrt(sq / count).clamp_min(1e-8)


def _fit_segmentation(
    net: ChartFeatureNet,
    charts_of: ChartSampler,
    labels: Tensor,
    train_ids: np.ndarray,
    rng: np.random.Generator,
    train: FCNTrainConfig,
    log: bool,
) -> float:
    """Train the FCN on per-pixel cross-entropy against the labels (K, n, n), drawing
    ``meshes_per_step`` training meshes per step from ``rng``. Returns the last step's loss."""
    import sys

    optimiser = torch.optim.Adam(net.fcn.parameters(), lr=train.lr)
    loss_value = float("nan")
    for step in range(train.steps):
        net.train()
        ids = rng.choice(train_ids, train.meshes_per_step)
        with torch.no_grad():
            x = net.normalize(charts_of(ids))  # (b K, 3, n, n)
        target = labels.repeat(len(ids), 1, 1)  # (b K, n, n)
        loss = nn.functional.cross_entropy(net.fcn(x), target)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        loss_value = loss.item()
        if log and (step % 50 == 0 or step == train.steps - 1):
            print(
                f"train-fcn: step {step + 1}/{train.steps} loss {loss_value:.4f}", file=sys.stderr
            )
    return loss_value


def _scale_and_score(
    net: ChartFeatureNet,
    charts_of: ChartSampler,
    labels_np: np.ndarray,
    train_ids: np.ndarray,
    eval_ids: np.ndarray,
    rng: np.random.Generator,
    num_classes: int,
) -> dict:
    """Set ``feature_scale`` from up to 64 random training meshes, then score the segmentation
    of the eval meshes against the labels (K, n, n) (``segmentation_scores``)."""
    # Features in units of the real features' RMS (see ChartFeatureNet).
    sample = train_ids[rng.permutation(len(train_ids))[:64]]
    f = torch.cat([net.features(charts_of(sample[s : s + 16])) for s in range(0, len(sample), 16)])
    net.feature_scale.fill_(float(torch.sqrt((f**2).mean()).clamp_min(1e-12)))
    predicted = torch.cat(
        [net.predict(charts_of(eval_ids[s : s + 16])) for s in range(0, len(eval_ids), 16)]
    )
    return segmentation_scores(
        predicted.cpu().numpy(), np.broadcast_to(labels_np, predicted.shape), num_classes
    )


def train_fcn(
    data_dir: str | os.PathLike,
    out_path: str | os.PathLike | None,
    steps: int | None = None,
    device: str | torch.device = "cpu",
    config: FCNConfig = FCNConfig(),
    train: FCNTrainConfig = FCNTrainConfig(),
    log: bool = False,
) -> tuple[ChartFeatureNet, dict]:
    """Train the chart FCN on a dataset's training meshes and save a weights-only checkpoint.

    Args:
        data_dir: dataset directory (``rank3dgan prepare``).
        out_path: checkpoint to write atomically (None: do not save).
        steps: optimiser steps (overrides ``train.steps``).
        device: training device.
        config: architecture.
        train: optimisation settings.
        log: print progress lines to stderr.

    Returns:
        The trained feature net and a summary (held-out pixel accuracy, mean IoU, seconds).
    """
    from rank3dgan.charts.multichart import template_operators
    from rank3dgan.data import load_dataset
    from rank3dgan.geometry.torch_ops import sample_charts, to_torch_sparse

    if steps is not None:
        train = dataclasses.replace(train, steps=int(steps))
    if train.steps < 1 or train.meshes_per_step < 1:
        raise EvaluationError(f"FCN training needs steps >= 1, got {train.steps}")
    start = time.perf_counter()
    device = torch.device(device)
    ds = load_dataset(data_dir)
    n = ds.chart_size
    if n % 4:
        raise EvaluationError(f"{ds.path}: chart size {n} is not divisible by 4")
    ops = template_operators(ds.template_verts, ds.faces, ds.structure, n)
    labels_np = chart_pixel_labels(ops.sampling, ds.part_labels, n)  # (K, n, n)
    labels = torch.from_numpy(labels_np).to(device)
    w = to_torch_sparse(ops.sampling, device)
    verts = torch.from_numpy(np.array(ds.verts, dtype=np.float32))  # (N, V, 3) copy
    train_ids = np.flatnonzero(ds.mesh_split == 0)
    eval_ids = np.flatnonzero(ds.mesh_split == 1)[: train.eval_meshes]
    if len(eval_ids) == 0:
        eval_ids = train_ids[: train.eval_meshes]
    if len(train_ids) == 0:
        raise EvaluationError(f"{ds.path}: no training meshes to fit the FCN on")

    def charts_of(ids: np.ndarray) -> Tensor:
        return sample_charts(w, verts[torch.from_numpy(ids)].to(device), n)  # (B, K, 3, n, n)

    mean, std = _chart_statistics(charts_of, train_ids)
    torch.manual_seed(train.seed)
    rng = np.random.default_rng(train.seed)
    kind = ds.structure.kind
    fcn = ChartFCN(len(ds.part_names), ds.structure.n_charts, kind, config)
    net = ChartFeatureNet(fcn, mean.float(), std.float()).to(device)
    loss_value = _fit_segmentation(net, charts_of, labels, train_ids, rng, train, log)
    scores = _scale_and_score(
        net, charts_of, labels_np, train_ids, eval_ids, rng, len(ds.part_names)
    )
    summary = {
        "data": str(ds.path),
        "steps": train.steps,
        "final_loss": loss_value,
        **scores,
        "eval_meshes": int(len(eval_ids)),
        "parameters": sum(p.numel() for p in net.fcn.parameters()),
        "feature_dim": config.feature_dim,
        "seconds": time.perf_counter() - start,
        "device": str(device),
    }
    net.info = summary
    if out_path is not None:
        save_fcn(net, out_path, ds, kind, summary)
        summary["out"] = str(out_path)
    return net, summary


def save_fcn(net: ChartFeatureNet, path: str | os.PathLike, ds, kind: str, summary: dict) -> Path:
    """Write the FCN checkpoint atomically (tensors, numbers and strings only)."""
    path = Path(path)
    state = {
        "format": FORMAT,
        "version": VERSION,
        "config": dataclasses.asdict(net.fcn.config),
        "kind": kind,
        "num_classes": int(net.fcn.head.out_channels),
        "num_charts": int(net.fcn.num_charts),
        "part_names": list(ds.part_names),
        "chart_size": int(ds.chart_size),
        "num_vertices": int(ds.template_verts.shape[0]),
        "mean": net.mean.cpu(),
        "std": net.std.cpu(),
        "feature_scale": net.feature_scale.cpu(),
        "state_dict": {k: v.cpu() for k, v in net.fcn.state_dict().items()},
        "summary": {k: v for k, v in summary.items() if isinstance(v, (int, float, str))},
    }
    with atomic_path(path) as tmp:
        torch.save(state, tmp)
    return path


def load_fcn(path: str | os.PathLike, device: str | torch.device = "cpu") -> ChartFeatureNet:
    """Load a chart FCN checkpoint (``weights_only=True``).

    Raises:
        EvaluationError: missing, unreadable or foreign file.
    """
    path = Path(path)
    if not path.is_file():
        raise EvaluationError(
            f"{path}: no FCN checkpoint there (make one with `rank3dgan train-fcn`)"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated / foreign files
        raise EvaluationError(f"{path}: unreadable FCN checkpoint ({exc})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise EvaluationError(f"{path}: not a {FORMAT} file (make one with `rank3dgan train-fcn`)")
    if state.get("version") != VERSION:
        raise EvaluationError(
            f"{path}: FCN checkpoint version {state.get('version')}, need {VERSION}"
        )
    cfg = state["config"]
    config = FCNConfig(tuple(cfg["widths"]), int(cfg["feature_dim"]), cfg["projection"])
    fcn = ChartFCN(int(state["num_classes"]), int(state["num_charts"]), state["kind"], config)
    fcn.load_state_dict(state["state_dict"])
    net = ChartFeatureNet(fcn, state["mean"], state["std"], state.get("feature_scale")).to(device)
    net.info = {**state.get("summary", {}), "path": str(path), "chart_size": state["chart_size"],
                "num_vertices": state["num_vertices"]}  # fmt: skip
    return net.eval()
