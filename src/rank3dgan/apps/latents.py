"""The trained model as the applications use it, and ``latents.json``: the exact (z, r) of every
mesh a command wrote, so the meshes can be regenerated bit for bit.

Generation runs one mesh per forward pass (batch 1): on CPU a batched convolution may round
differently from a single one (measured: 6e-8 m apart), so a fixed batch size makes each mesh
depend only on its own (z, r) and the checkpoint. z vectors and r values are stored as the
exact float32 values (JSON floats print float32 values exactly), beside the seed that drew z.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rank3dgan.atomic import atomic_path

FORMAT = "rank3dgan-latents"
VERSION = 1
Z_RECIPE = "torch.randn(count, latent_dim, generator=torch.Generator().manual_seed(seed))"
"""How generate draws z from its seed (what ``TrainedModel.sample_latents`` does)."""


class LatentsError(ValueError):
    """A latents.json that cannot be used as given; the message names the fix."""


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 22) -> str:
    """Hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


@dataclass
class LoadedModel:
    """A checkpoint loaded for the applications."""

    model: Any
    """The ``rank3dgan.trained.TrainedModel`` or a ``rank3dgan.baselines`` model."""
    path: Path
    """Checkpoint file."""
    sha256: str
    """Hex SHA-256 of the checkpoint file."""

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return tuple(self.model.attribute_names)

    def attribute_index(self, name: str) -> int:
        """Column of ``name`` in r.

        Raises:
            ValueError: the model has no such attribute (the message lists its attributes).
        """
        names = self.attribute_names
        if name not in names:
            known = ", ".join(names) if names else "none (an unconditional model)"
            raise ValueError(f"{self.path}: unknown attribute {name!r}; this model has: {known}")
        return names.index(name)

    def default_attribute(self, name: str | None) -> int:
        """Column of ``name``, or of the model's only attribute when ``name`` is None."""
        if name is not None:
            return self.attribute_index(name)
        if len(self.attribute_names) != 1:
            raise ValueError(
                f"{self.path}: give --attribute, one of {', '.join(self.attribute_names)}"
                if self.attribute_names
                else f"{self.path}: this model is unconditional (no attributes to edit)"
            )
        return 0

    @property
    def fixed_topology(self) -> bool:
        """Whether every mesh has the model's template faces (Rank3DGAN, linear baseline)."""
        return bool(getattr(self.model, "fixed_topology", True))

    def require_correspondence(self, what: str) -> None:
        """Refuse a model whose meshes have their own topology, for a command that needs the
        template correspondence.

        Raises:
            ValueError: the model is a voxel or AtlasNet baseline.
        """
        if not self.fixed_topology:
            raise ValueError(
                f"{self.path}: a {self.model.kind} baseline makes meshes of their own topology,"
                f" and {what} needs meshes on the template's faces (a Rank3DGAN or linear"
                " model); use generate or evaluate with this checkpoint"
            )

    def mesh_list(self, z: torch.Tensor, r: torch.Tensor) -> list[tuple[np.ndarray, np.ndarray]]:
        """G(z, r) as (verts (V_m, 3) float32, faces (F_m, 3)) per code, one pass per mesh."""
        if self.fixed_topology:
            return [(v, self.model.faces) for v in self.meshes(z, r)]
        return [self.model.mesh_list(z[i : i + 1], r[i : i + 1])[0] for i in range(len(z))]

    def meshes(self, z: torch.Tensor, r: torch.Tensor) -> np.ndarray:
        """G(z, r) lifted to meshes, one forward pass per mesh (see the module docstring).

        Args:
            z: (M, latent_dim) float32.
            r: (M, A) float32.

        Returns:
            (M, V, 3) float32 metres.
        """
        out = [
            self.model.meshes(z[i : i + 1], r[i : i + 1]).cpu().numpy()[0] for i in range(len(z))
        ]
        return np.stack(out) if out else np.zeros((0, len(self.model.template_verts), 3))


def load_model(path: str | os.PathLike, device: str = "cpu") -> LoadedModel:
    """Load a checkpoint (``rank3dgan train`` or ``rank3dgan baseline train``) for generate /
    edit / transfer.

    Raises:
        TrainingError (a ValueError): missing, unreadable or foreign file.
    """
    from rank3dgan.baselines import load_system
    from rank3dgan.trained.checkpoint import open_checkpoint

    opened = open_checkpoint(path, digest=True)  # one read: the bytes, their hash, the dict
    key = (str(opened.path.resolve()), opened.sha256, str(device))
    if key not in _CACHE:  # rebuilding W and L costs ~0.5 s; reuse it for the same file bytes
        model = load_system(opened, device)
        _CACHE.clear()
        _CACHE[key] = model
    return LoadedModel(model=_CACHE[key], path=opened.path, sha256=opened.sha256)


_CACHE: dict[tuple[str, str, str], Any] = {}
"""The last checkpoint loaded, keyed by path, SHA-256 and device (read-only use)."""


def check_r(value: float, what: str) -> float:
    """``value`` if it lies in [-1, 1], the range G was trained on."""
    value = float(value)
    if not -1.0 <= value <= 1.0:
        raise ValueError(
            f"{what} = {value:g} is outside [-1, 1], the range the model was trained on"
        )
    return value


def latents_record(
    loaded: LoadedModel,
    command: str,
    z: torch.Tensor,
    r: torch.Tensor,
    files: list[str],
    mesh_format: str,
    z_seed: int | None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The latents.json content of a command's output.

    Args:
        z: (Z, latent_dim) the distinct codes.
        r: (M, A) one row per mesh; mesh m uses ``z[z_index[m]]`` given in ``extra["z_index"]``
            or, when absent, z row m (Z == M).
        files: M file names (relative to the output folder).
    """
    extra = dict(extra or {})
    z_index = extra.pop("z_index", list(range(len(files))))
    names = loaded.attribute_names
    meshes = [
        {
            "file": name,
            "z_index": int(zi),
            "r": [float(v) for v in row],
            "r_named": {a: float(v) for a, v in zip(names, row, strict=True)},
        }
        for name, zi, row in zip(files, z_index, r.cpu().numpy(), strict=True)
    ]
    return {
        "format": FORMAT,
        "version": VERSION,
        "command": command,
        "checkpoint": str(loaded.path),
        "checkpoint_sha256": loaded.sha256,
        "attribute_names": list(names),
        "latent_dim": int(loaded.model.latent_dim),
        "mesh_format": mesh_format,
        "z_seed": z_seed,
        "z_recipe": Z_RECIPE if z_seed is not None else None,
        "generation": "float32, one mesh per forward pass (batch 1), G EMA + cone-smoothed lift",
        "z": [[float(v) for v in row] for row in z.cpu().numpy()],
        "meshes": meshes,
        **extra,
    }


def write_latents(record: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write latents.json atomically."""
    path = Path(path)
    lines = []
    for key, value in record.items():
        if isinstance(value, list) and value and isinstance(value[0], list | dict):
            rows = ",\n".join(f"  {json.dumps(item)}" for item in value)  # one z / mesh a line
            lines.append(f" {json.dumps(key)}: [\n{rows}\n ]")
        else:
            lines.append(f" {json.dumps(key)}: {json.dumps(value)}")
    with atomic_path(path) as tmp:
        tmp.write_text("{\n" + ",\n".join(lines) + "\n}\n")
    return path


def read_latents(path: str | os.PathLike) -> dict[str, Any]:
    """Read and check a latents.json.

    Raises:
        LatentsError: missing, not JSON, or not a rank3dgan latents file.
    """
    path = Path(path)
    if not path.is_file():
        raise LatentsError(f"{path}: no such file (a latents.json written by generate or edit)")
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LatentsError(f"{path}: not JSON ({exc})") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise LatentsError(f"{path}: not a {FORMAT} file")
    if record.get("version") != VERSION:
        raise LatentsError(f"{path}: latents version {record.get('version')}, need {VERSION}")
    for key in ("z", "meshes", "attribute_names", "checkpoint_sha256"):
        if key not in record:
            raise LatentsError(f"{path}: has no {key!r} entry")
    return record


def latents_tensors(record: dict[str, Any], latent_dim: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-mesh (z, r) of a latents record: (M, latent_dim) and (M, A) float32."""
    z_all = torch.tensor(record["z"], dtype=torch.float32).reshape(-1, latent_dim)
    index = torch.tensor([m["z_index"] for m in record["meshes"]], dtype=torch.long)
    r = torch.tensor([m["r"] for m in record["meshes"]], dtype=torch.float32)
    return z_all[index], r.reshape(len(index), len(record["attribute_names"]))


def resolve_checkpoint(record: dict[str, Any], latents_path: Path, checkpoint: str | None) -> Path:
    """The checkpoint to regenerate with: the one given, else the recorded path (as written,
    then relative to the latents file's folder)."""
    if checkpoint is not None:
        return Path(checkpoint)
    recorded = Path(record.get("checkpoint", ""))
    for candidate in (recorded, latents_path.parent / recorded):
        if candidate.is_file():
            return candidate
    raise LatentsError(
        f"{latents_path}: its checkpoint {recorded} is not there; pass --checkpoint CKPT"
    )


def regenerate(
    latents: str | os.PathLike, checkpoint: str | os.PathLike | None = None, device: str = "cpu"
) -> tuple[LoadedModel, dict[str, Any], list[tuple[np.ndarray, np.ndarray]]]:
    """Regenerate the meshes of a latents.json (bit for bit on the same CPU torch build).

    Args:
        latents: the latents.json of a generate or edit output.
        checkpoint: the checkpoint; None uses the recorded path.

    Returns:
        ``(model, record, meshes)``: M (verts (V, 3) float32 metres, faces) in the record's
        order.

    Raises:
        LatentsError: bad file, or the checkpoint's SHA-256 differs from the recorded one.
    """
    latents = Path(latents)
    record = read_latents(latents)
    loaded = load_model(resolve_checkpoint(record, latents, checkpoint), device)
    if loaded.sha256 != record["checkpoint_sha256"]:
        raise LatentsError(
            f"{loaded.path}: SHA-256 {loaded.sha256[:12]}... differs from the "
            f"{record['checkpoint_sha256'][:12]}... recorded in {latents}; pass the checkpoint "
            "that wrote it"
        )
    if list(record["attribute_names"]) != list(loaded.attribute_names):
        raise LatentsError(f"{latents}: attributes do not match {loaded.path}")
    z, r = latents_tensors(record, loaded.model.latent_dim)
    dev = loaded.model.device
    return loaded, record, loaded.mesh_list(z.to(dev), r.to(dev))
