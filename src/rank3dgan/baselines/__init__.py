"""The paper's comparison systems and the linear anchor, trained on a dataset directory like
Rank3DGAN and loaded by the same applications.

- ``linear``: PCA of the training meshes + a logistic ranker on coefficient differences
  (``rank3dgan.baselines.linear``); its meshes share the template's faces, so generate, edit,
  transfer, the viewer and evaluate use it as a Rank3DGAN model.
- ``voxel``: Wu et al.'s 3D-GAN with a rank head (``rank3dgan.baselines.voxel``), meshes by
  marching cubes.
- ``atlasnet``: AtlasNet with r beside the shape code and a PointNet ranker
  (``rank3dgan.baselines.atlasnet``), meshes from the triangulated patches.

    path = train_baseline("linear", "data/lite3000", "runs/linear")
    model = load_baseline(path)
    meshes = model.mesh_list(model.sample_latents(4, seed=0), 0.5)   # [(verts, faces), ...]

:func:`load_system` loads a checkpoint of either format (Rank3DGAN or baseline) from one read
of the file, dispatching on the format it holds; use it wherever either may be given.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import Any

import torch

from rank3dgan.baselines.common import (
    FORMAT,
    KINDS,
    BaselineError,
    BaselineModel,
    check_kind,
    read_baseline,
    save_baseline,
)
from rank3dgan.trained.checkpoint import CheckpointFile, open_checkpoint
from rank3dgan.trained.config import TrainingError
from rank3dgan.trained.model import load_checkpoint

CHECKPOINT = "checkpoint-last.pt"
"""The checkpoint's name in a baseline run directory (as ``rank3dgan train`` names its own)."""

_API = {
    "linear": ("linear_config", "train_linear", "LinearSlider"),
    "gmm": ("gmm_config", "train_gmm", "MixtureSlider"),
    "voxel": ("voxel_config", "train_voxel", "VoxelModel"),
    "atlasnet": ("atlasnet_config", "train_atlasnet", "AtlasNetModel"),
}
"""kind -> its module's config-from-dict function, training function and model class (each
module also has ``PRESETS``, name -> config, the first being the default)."""

__all__ = [
    "CHECKPOINT",
    "FORMAT",
    "KINDS",
    "BaselineError",
    "BaselineModel",
    "is_baseline",
    "load_baseline",
    "load_system",
    "presets",
    "resolve_config",
    "train_baseline",
]


def _module(kind: str) -> ModuleType:
    return importlib.import_module(f"rank3dgan.baselines.{check_kind(kind)}")


def presets(kind: str) -> dict[str, Any]:
    """The kind's presets, name -> config dataclass (the first is the default)."""
    return _module(kind).PRESETS


def resolve_config(
    kind: str, preset: str | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The configuration of a baseline as a dict: the preset (default: the kind's first) with
    ``overrides`` applied, validated.

    Raises:
        BaselineError: unknown kind, preset or field, or a value the kind refuses.
    """
    known = presets(kind)
    name = preset or next(iter(known))
    if name not in known:
        raise BaselineError(f"unknown {kind} preset {name!r}; choose one of {', '.join(known)}")
    values = {**asdict(known[name]), **(overrides or {})}
    return asdict(getattr(_module(kind), _API[kind][0])(values))


def _train(kind: str, dataset: Any, config: dict, device: str, log: Callable | None):
    module = _module(kind)
    cfg = getattr(module, _API[kind][0])(config)
    if kind in ("linear", "gmm"):  # closed form: no device, no progress
        return getattr(module, _API[kind][1])(dataset, cfg)
    return getattr(module, _API[kind][1])(dataset, cfg, device, log)


def train_baseline(
    kind: str,
    data: str | os.PathLike,
    out: str | os.PathLike,
    preset: str | None = None,
    overrides: dict[str, Any] | None = None,
    device: str = "cpu",
    overwrite: bool = False,
    log: Callable[[str], None] | None = None,
) -> Path:
    """Train a baseline on a dataset directory and write ``out/checkpoint-last.pt`` and
    ``out/record.json`` (the configuration and what training measured).

    The run directory is staged beside ``out`` and renamed into place, so an interrupted run
    leaves nothing half-written.

    Returns:
        The checkpoint path.

    Raises:
        BaselineError: unknown kind or preset, a dataset without pairs, an ``out`` that exists
            (without ``overwrite``).
        rank3dgan.data.DatasetError: the dataset directory is missing or damaged.
    """
    from rank3dgan.data import load_dataset

    config = resolve_config(kind, preset, overrides)
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise BaselineError(f"{out}: exists and is not empty; pass --overwrite or another --out")
    dataset = load_dataset(data)
    state, record = _train(kind, dataset, config, device, log)
    record = {
        **record,
        "kind": kind,
        "preset": preset or next(iter(presets(kind))),
        "data": str(Path(data)),
        "dataset_hash": dataset.meta.get("content_hash"),
        "source": dataset.meta.get("source"),
        "device": device,
        "torch_threads": torch.get_num_threads(),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        save_baseline(stage / CHECKPOINT, kind, config, state, dataset.attribute_names, record)
        text = json.dumps({"kind": kind, "config": config, "record": record}, indent=2)
        (stage / "record.json").write_text(text + "\n")
        if out.exists():
            shutil.rmtree(out)
        os.replace(stage, out)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return out / CHECKPOINT


def is_baseline(path: str | os.PathLike | CheckpointFile) -> bool:
    """Whether a file is a baseline checkpoint (False for anything else, readable or not).

    It reads the file: to load one of either format, call :func:`load_system` instead of this
    and then a loader (one read, not two).
    """
    try:
        return open_checkpoint(path).format == FORMAT
    except TrainingError:
        return False


def load_baseline(path: str | os.PathLike | CheckpointFile, device: str = "cpu") -> BaselineModel:
    """Rebuild a baseline model from its checkpoint (a path or a ``CheckpointFile`` read).

    Raises:
        BaselineError: missing, unreadable or foreign file.
    """
    ckpt = read_baseline(path)
    kind = ckpt["kind"]
    model = getattr(_module(kind), _API[kind][2])
    return model(
        ckpt["state"], tuple(ckpt["attribute_names"]), ckpt["config"], ckpt["record"], device
    )


def load_system(
    path: str | os.PathLike | CheckpointFile, device: str = "cpu", calibrated: bool = True
) -> Any:
    """The model a checkpoint of either format holds, from one read of the file.

    Args:
        path: a checkpoint file or run directory (``rank3dgan train`` or ``rank3dgan baseline
            train``), or a ``CheckpointFile`` already read (``open_checkpoint``).
        device: where the networks run.
        calibrated: for a Rank3DGAN model, apply its stored slider calibration.

    Returns:
        A ``rank3dgan.trained.TrainedModel`` or a :class:`BaselineModel`.

    Raises:
        TrainingError: missing, unreadable or foreign file. BaselineError: a damaged baseline.
    """
    opened = open_checkpoint(path)
    if opened.format == FORMAT:
        return load_baseline(opened, device)
    return load_checkpoint(opened, device, calibrated=calibrated)
