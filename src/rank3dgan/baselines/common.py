"""What every baseline shares: the checkpoint file, the dataset's pairs as arrays, and the
interface the applications use.

A baseline checkpoint is a dict of tensors, numbers, strings, lists and dicts only (read with
``torch.load(..., weights_only=True)``), written atomically:

    {"format": "rank3dgan-baseline", "version": 1, "kind": "linear" | "gmm" | "voxel" | "atlasnet",
     "config": {...}, "state": {name: tensor}, "attribute_names": [...],
     "record": {...}}                                # what training measured (time, sizes)

Every baseline model generates meshes from (z, r) with z ~ N(0, I) drawn by the same recipe as
the Rank3DGAN model (``sample_latents``) and r in [-1, 1] per attribute. A baseline whose
meshes share the dataset template's faces (``fixed_topology``) also offers ``meshes`` (a
(B, V, 3) tensor) and ``encode``, so generate, edit, transfer and the viewer use it as they use
a trained Rank3DGAN model; the others give ``mesh_list`` (one vertex and face array per mesh).
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from rank3dgan.atomic import atomic_path
from rank3dgan.models.latents import draw_latents
from rank3dgan.trained.checkpoint import CheckpointFile, open_checkpoint
from rank3dgan.trained.config import TrainingError

FORMAT = "rank3dgan-baseline"
VERSION = 1
KINDS = ("linear", "gmm", "voxel", "atlasnet")


class BaselineError(ValueError):
    """A baseline request or file that cannot be used as given; the message names the fix."""


def save_baseline(
    path: str | os.PathLike,
    kind: str,
    config: dict[str, Any],
    state: dict[str, Tensor],
    attribute_names: tuple[str, ...],
    record: dict[str, Any],
) -> Path:
    """Write a baseline checkpoint atomically (an interrupted save leaves no file)."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "config": dict(config),
        "state": {k: v.detach().cpu() for k, v in state.items()},
        "attribute_names": list(attribute_names),
        "record": dict(record),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def read_baseline(path: str | os.PathLike | CheckpointFile) -> dict[str, Any]:
    """Load a baseline checkpoint dict (weights only: no pickled code runs).

    Args:
        path: a checkpoint file, a run directory, or a ``CheckpointFile`` already read
            (``rank3dgan.trained.checkpoint.open_checkpoint``).

    Raises:
        BaselineError: missing, unreadable, not a baseline checkpoint, or of a newer version.
    """
    try:
        opened = open_checkpoint(path)
    except TrainingError as exc:  # missing or unreadable
        raise BaselineError(str(exc)) from None
    ckpt, path = opened.state, opened.path
    if ckpt.get("format") != FORMAT:
        raise BaselineError(f"{path}: not a rank3dgan baseline checkpoint")
    if int(ckpt.get("version", 0)) > VERSION:
        raise BaselineError(f"{path}: baseline version {ckpt['version']} is newer than this code")
    if ckpt.get("kind") not in KINDS:
        raise BaselineError(f"{path}: unknown baseline kind {ckpt.get('kind')!r}")
    return ckpt


def check_kind(kind: str) -> str:
    """``kind`` if it names a baseline.

    Raises:
        BaselineError: it does not (the message lists the kinds).
    """
    if kind not in KINDS:
        raise BaselineError(f"unknown baseline kind {kind!r}; choose one of {', '.join(KINDS)}")
    return kind


def training_pairs(dataset: Any, split: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The dataset's pairs of one split whose meshes are both in the training meshes.

    Args:
        dataset: a ``rank3dgan.data.Dataset``.
        split: 0 for training pairs, 1 for held-out pairs.

    Returns:
        i (P,) int64, j (P,) int64, labels (P, A) int8 (1, 0 or -1 for not compared).

    Raises:
        BaselineError: the dataset has no such pairs (the message names the fix).
    """
    pairs = dataset.pairs
    keep = pairs.split == split
    if split == 0:
        train = dataset.mesh_split == 0
        keep &= train[pairs.i] & train[pairs.j]
    if not keep.any() or not (pairs.labels[keep] != -1).any():
        which = "training" if split == 0 else "held-out"
        raise BaselineError(
            f"{dataset.path}: no {which} pairs to learn a ranker from; prepare the dataset with "
            "`rank3dgan prepare ... --pairs N`"
        )
    return pairs.i[keep], pairs.j[keep], pairs.labels[keep]


def real_score_quantiles(scores: Tensor, q: Tensor) -> Tensor:
    """Quantiles of real rank scores, per attribute.

    Args:
        scores: (N, A) scores of real meshes.
        q: (B, A) quantile levels in [0, 1].

    Returns:
        (B, A) the scores at those levels (linear interpolation between order statistics).
    """
    s = torch.sort(scores, dim=0).values  # (N, A)
    pos = q.clamp(0, 1) * (len(s) - 1)  # (B, A)
    lo = pos.floor().long()
    hi = (lo + 1).clamp_max(len(s) - 1)
    frac = pos - lo.to(pos.dtype)
    low = torch.gather(s, 0, lo)
    high = torch.gather(s, 0, hi)
    return low + frac * (high - low)


def score_levels(scores: Tensor, values: Tensor) -> Tensor:
    """The inverse of ``real_score_quantiles``: levels in [0, 1] of ``values`` (B, A) among
    the real scores (N, A), interpolated, clipped at the ends."""
    s = torch.sort(scores, dim=0).values  # (N, A)
    n = len(s)
    out = torch.empty_like(values)
    grid = torch.linspace(0, 1, n, dtype=values.dtype, device=values.device)
    for a in range(values.shape[1]):
        out[:, a] = torch.from_numpy(
            np.interp(values[:, a].cpu().numpy(), s[:, a].cpu().numpy(), grid.cpu().numpy())
        ).to(values)
    return out


def state_part(state: dict[str, Tensor], prefix: str) -> dict[str, Tensor]:
    """The entries of a flat state dict under ``prefix``, with the prefix removed (one
    network's ``state_dict``)."""
    return {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}


class BaselineModel(ABC):
    """The interface of a loaded baseline (subclasses build their networks and define
    ``mesh_list``)."""

    def __init__(
        self,
        attribute_names: tuple[str, ...],
        config: dict[str, Any],
        record: dict[str, Any],
        device: str | torch.device = "cpu",
    ) -> None:
        self.device = torch.device(device)
        self.attribute_names = tuple(attribute_names)
        self.config = dict(config)
        self.record = dict(record)

    kind: str = ""
    attribute_names: tuple[str, ...] = ()
    latent_dim: int = 0
    device: torch.device = torch.device("cpu")
    step: int = 0
    """Training steps (0 for the closed-form linear baseline)."""
    fixed_topology: bool = False
    """Whether every mesh has the dataset template's faces (``faces``)."""
    config: dict[str, Any]
    record: dict[str, Any]

    @property
    def num_attributes(self) -> int:
        return len(self.attribute_names)

    def sample_latents(self, count: int, seed: int | None = None) -> Tensor:
        """``count`` codes z ~ N(0, I), shape (count, latent_dim), drawn as Rank3DGAN's are."""
        return draw_latents(count, self.latent_dim, seed, self.device)

    def _r(self, z: Tensor, r: Tensor | float | None) -> Tensor:
        """r in any broadcastable form -> (B, A) on ``device``."""
        r = torch.as_tensor(0.0 if r is None else r, dtype=torch.float32, device=self.device)
        return r.expand(z.shape[0], self.num_attributes) if r.dim() < 2 else r

    @abstractmethod
    def mesh_list(
        self, z: Tensor, r: Tensor | float | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Meshes of (z, r): per code, verts (V_b, 3) float32 metres and faces (F_b, 3) int64."""
