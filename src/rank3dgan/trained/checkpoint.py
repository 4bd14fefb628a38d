"""The checkpoint file: state dicts plus the config that rebuilds the models.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts only, written atomically
(temp file + ``os.replace``) and read with ``torch.load(..., weights_only=True)``. It holds
everything generation needs: G (EMA), E, D, the chart structure, the template (which rebuilds
W and L), the normalisation statistics, the attribute names, the chart size and both configs.
:func:`rank3dgan.trained.load_checkpoint` turns one into a :class:`~rank3dgan.trained.TrainedModel`.

:func:`open_checkpoint` is the one place a checkpoint file is read, of either format (this one
or a baseline's): its bytes once, their SHA-256 when asked, and ``torch.load`` of those bytes.
The loaders take its :class:`CheckpointFile` wherever they take a path, so a caller that must
look at the format first (``rank3dgan.baselines.load_system``) reads the file only once.
"""

from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from rank3dgan.atomic import atomic_path
from rank3dgan.trained.config import TrainingError

FORMAT = "rank3dgan-checkpoint"
VERSION = 1
LAST = "checkpoint-last.pt"


def checkpoint_file(path: str | os.PathLike) -> Path:
    """``path`` itself, or ``path/checkpoint-last.pt`` when ``path`` is a run directory that
    holds one (so a run directory works wherever a checkpoint file is asked for)."""
    path = Path(path)
    return path / LAST if path.is_dir() and (path / LAST).is_file() else path


def save_checkpoint(state: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write a checkpoint atomically: an interrupted save leaves the previous file intact."""
    path = Path(path)
    state = {"format": FORMAT, "version": VERSION, **state}
    with atomic_path(path) as tmp:
        torch.save(state, tmp)
    return path


@dataclass(frozen=True)
class CheckpointFile:
    """A checkpoint file read once (:func:`open_checkpoint`)."""

    path: Path
    """The file read (a run directory resolved to its ``checkpoint-last.pt``)."""
    state: dict[str, Any]
    """What ``torch.load`` made of its bytes: a dict of either format."""
    sha256: str | None = None
    """Hex SHA-256 of those bytes (None unless asked for)."""

    @property
    def format(self) -> str | None:
        """The ``format`` field: ``rank3dgan-checkpoint``, ``rank3dgan-baseline`` or None."""
        return self.state.get("format")


def open_checkpoint(
    path: str | os.PathLike | CheckpointFile,
    device: str | torch.device = "cpu",
    digest: bool = False,
) -> CheckpointFile:
    """Read a checkpoint file of any format once: its bytes, ``torch.load`` of them
    (``weights_only=True``: no pickled code runs) and, with ``digest``, their SHA-256.

    A :class:`CheckpointFile` is returned as it is, so every loader accepts one; asking the
    digest of one read without it is an error, since hashing would read the file again.

    Raises:
        TrainingError: the file is missing, unreadable or not a dict.
    """
    if isinstance(path, CheckpointFile):
        if digest and path.sha256 is None:
            raise TrainingError(f"{path.path}: opened without its SHA-256; open it with digest")
        return path
    path = checkpoint_file(path)
    if not path.is_file():
        raise TrainingError(
            f"{path}: no checkpoint there (train with `rank3dgan train` or"
            " `rank3dgan baseline train` first)"
        )
    try:
        data = path.read_bytes()
        state = torch.load(io.BytesIO(data), map_location=device, weights_only=True)
    except Exception as exc:  # torch raises several types for truncated / foreign files
        raise TrainingError(f"{path}: unreadable checkpoint ({exc})") from None
    if not isinstance(state, dict):
        raise TrainingError(f"{path}: not a {FORMAT} file")
    sha256 = hashlib.sha256(data).hexdigest() if digest else None
    return CheckpointFile(path=path, state=state, sha256=sha256)


def read_checkpoint(
    path: str | os.PathLike | CheckpointFile, device: str | torch.device = "cpu"
) -> dict:
    """Load a Rank3DGAN checkpoint dict (``weights_only=True``: no pickled code runs).

    Args:
        path: a checkpoint file, a run directory, or a :class:`CheckpointFile` already read.
        device: where the tensors are loaded (a :class:`CheckpointFile` keeps its own).

    Raises:
        TrainingError: the file is missing, unreadable or not a rank3dgan checkpoint.
    """
    opened = open_checkpoint(path, device)
    state = opened.state
    if state.get("format") != FORMAT:
        raise TrainingError(f"{opened.path}: not a {FORMAT} file")
    if state.get("version") != VERSION:
        raise TrainingError(
            f"{opened.path}: checkpoint version {state.get('version')}, need {VERSION}"
        )
    return state


SHIPPED_KEYS = (
    "config",
    "model_config",
    "structure",
    "normalizer",
    "generator_ema",
    "critic",
    "encoder",
    "epoch",
    "step",
    "template_verts",
    "faces",
    "chart_size",
    "attribute_names",
)
OPTIONAL_KEYS = (
    "basis",
    "calibration",
    "calibration_record",
    "scorer",
    "coefficient_offset",
    "coefficient_offset_record",
)
"""Keys a shipped model keeps when the checkpoint has them (newer runs)."""


def export_model(
    path: str | os.PathLike,
    out: str | os.PathLike,
    extra: dict | None = None,
    half: bool = False,
) -> Path:
    """Write a slim copy of a checkpoint holding only what :func:`load_checkpoint` needs.

    Optimiser states, RNG states and the non-EMA generator are dropped (they only serve
    ``--resume``), so a shipped model is a few MB.

    Args:
        path: a training checkpoint.
        out: the file to write (atomically).
        extra: JSON-friendly metadata stored under ``"info"`` (e.g. the training command).
        half: store the network weights as float16 (half the size; they are cast back to
            float32 on load, so generation stays deterministic).

    Returns:
        The written path.
    """
    state = read_checkpoint(path)
    missing = [k for k in SHIPPED_KEYS if k not in state]
    if missing:
        raise TrainingError(f"{path}: checkpoint lacks {missing}; is it from `rank3dgan train`?")
    slim = {k: state[k] for k in SHIPPED_KEYS}
    slim.update({k: state[k] for k in OPTIONAL_KEYS if state.get(k) is not None})
    if half:
        for key in ("generator_ema", "critic", "encoder"):
            slim[key] = {
                name: t.half() if t.is_floating_point() else t for name, t in slim[key].items()
            }
    slim["info"] = dict(extra or {}, half=half)
    return save_checkpoint(slim, out)
