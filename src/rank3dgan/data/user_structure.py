"""Structures and part labels supplied by users with their own meshes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from rank3dgan.atomic import atomic_path
from rank3dgan.data.errors import DatasetError
from rank3dgan.data.source import Structure


def read_structure_json(path: str | Path, n_verts: int) -> Structure:
    """A structure file: ``{"landmarks": {name: vertex_id}, "triplets": [[n1, n2, n3], ...]}``.

    A disk-type mesh gives ``"quadruplets": [[n1, n2, n3, n4]]`` (boundary order) instead.

    Raises:
        DatasetError: missing file or key, unknown landmark name, id out of range.
    """
    path = Path(path)
    if not path.exists():
        raise DatasetError(
            f"{path}: structure file missing; write its landmarks and triplets (docs/own-data.md)"
            f" or propose them with 'rank3dgan structure propose MESH --out {path}'"
        )
    try:
        d = json.loads(path.read_text())
        lm = {str(k): int(v) for k, v in d["landmarks"].items()}
    except (json.JSONDecodeError, KeyError, AttributeError, TypeError, ValueError) as e:
        raise DatasetError(f"{path}: needs a 'landmarks' object name -> vertex id ({e})") from e
    kind = "disk" if "quadruplets" in d else "sphere"
    groups = d.get("quadruplets" if kind == "disk" else "triplets")
    size = 4 if kind == "disk" else 3
    if not groups or any(len(g) != size for g in groups):
        raise DatasetError(f"{path}: needs 'triplets' (lists of 3 names) or 'quadruplets' (4)")
    unknown = {n for g in groups for n in g} - set(lm)
    if unknown:
        raise DatasetError(f"{path}: groups use unknown landmarks {sorted(unknown)}")
    bad = [n for n, v in lm.items() if not 0 <= v < n_verts]
    if bad:
        raise DatasetError(f"{path}: landmarks {bad} are outside the mesh's {n_verts} vertices")
    return Structure.from_names(lm, groups, kind)


def structure_record(structure: Structure, **extra: Any) -> dict[str, Any]:
    """A structure file's content: what `read_structure_json` reads, with `extra` keys after.

    Returns:
        ``{"kind", "landmarks": {name: vertex_id}, "triplets" | "quadruplets": [[names]], ...}``.
    """
    names = structure.landmark_names
    key = "quadruplets" if structure.kind == "disk" else "triplets"
    return {
        "kind": structure.kind,
        "landmarks": dict(zip(names, structure.landmarks, strict=True)),
        key: [[names[k] for k in chart] for chart in structure.charts],
        **extra,
    }


def write_structure_json(path: str | Path, record: dict[str, Any]) -> Path:
    """Write a structure file atomically (a temporary file beside it, then ``os.replace``)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(_dump(record))
    return path


def _dump(record: dict[str, Any]) -> str:
    """JSON with one landmark or chart a line."""
    lines = []
    for key, value in record.items():
        if isinstance(value, dict) and value:
            items = [f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in value.items()]
        elif isinstance(value, list) and value and isinstance(value[0], list):
            items = [f"  {json.dumps(v)}" for v in value]
        else:
            lines.append(f" {json.dumps(key)}: {json.dumps(value)}")
            continue
        bracket = "{}" if isinstance(value, dict) else "[]"
        inner = ",\n".join(items)
        lines.append(f" {json.dumps(key)}: {bracket[0]}\n{inner}\n {bracket[1]}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def structure_from_arrays(
    landmarks: np.ndarray, groups: np.ndarray, n_verts: int, where: str
) -> Structure:
    """A structure from (L,) landmark ids and (K, 3) triplets or (K, 4) quadruplets."""
    landmarks = np.asarray(landmarks, dtype=np.int64).ravel()
    groups = np.asarray(groups, dtype=np.int64)
    if groups.ndim != 2 or groups.shape[1] not in (3, 4):
        raise DatasetError(f"{where}: triplets must be (K, 3) or quadruplets (K, 4)")
    if ((landmarks < 0) | (landmarks >= n_verts)).any():
        raise DatasetError(f"{where}: landmark ids outside [0, {n_verts})")
    if ((groups < 0) | (groups >= len(landmarks))).any():
        raise DatasetError(f"{where}: triplet index outside the landmark list")
    names = tuple(f"l{k}" for k in range(len(landmarks)))
    lm = tuple(int(x) for x in landmarks)
    g = tuple(tuple(int(x) for x in row) for row in groups)
    return Structure(lm, g, names)
