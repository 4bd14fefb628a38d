"""``rank3dgan generate``: meshes of G(z, r) for fixed z and r swept over [-1, 1] (paper §5,
applications), with a picture of the sweep and the exact latents.

    result = generate("models/body-weight-cpu.pt", "out/weight", attributes=("weight",), steps=7)

One attribute gives a line of ``steps`` meshes per z, two a ``steps`` x ``steps`` plane; the other
attributes are held at ``fixed`` values (default 0, or U(-1, 1) with ``random_r``). ``count``
codes z are drawn from ``seed``. The output folder holds the meshes (file names carry the r
values), ``grid.png`` (every mesh with one camera, front and side) and ``latents.json``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rank3dgan.apps.latents import (
    LoadedModel,
    check_r,
    latents_record,
    load_model,
    regenerate,
    write_latents,
)
from rank3dgan.apps.meshio import check_format, staged_dir, write_mesh

MAX_MESHES = 1000
"""Meshes one call may write (a guard against a mistyped --steps or --count)."""


@dataclass
class GenerateResult:
    """What a generate (or edit) call wrote."""

    out: Path
    """The output folder."""
    files: list[Path] = field(default_factory=list)
    """Mesh files, in latents.json order."""
    grid: Path | None = None
    """grid.png (None when not drawn)."""
    latents: Path | None = None
    """latents.json."""
    verts: np.ndarray | None = None
    """(M, V, 3) float32 metres, the meshes written (None for a model whose meshes have their
    own topology)."""
    info: dict[str, Any] = field(default_factory=dict)
    """Command-specific numbers (e.g. edit's encoded r)."""

    @classmethod
    def folder(
        cls,
        out: str | os.PathLike,
        files: list[str],
        drawn: bool,
        verts: np.ndarray,
        info: dict[str, Any] | None = None,
    ) -> GenerateResult:
        """The result of ``write_output`` into the folder ``out``."""
        out = Path(out)
        return cls(
            out=out,
            files=[out / f for f in files],
            grid=out / "grid.png" if drawn else None,
            latents=out / "latents.json",
            verts=verts,
            info=dict(info or {}),
        )


def r_tag(name: str, value: float, digits: int = 3) -> str:
    """``weight+0.500``: an attribute value in a file name."""
    return f"{name}{value:+.{digits}f}"


def r_label(name: str, value: float) -> str:
    """``weight=+0.50``: an attribute value in a picture label."""
    return f"{name}={value:+.2f}"


def parse_fixed(items: Sequence[str] | Mapping[str, float] | None) -> dict[str, float]:
    """``["weight=0.8", ...]`` (or a dict) -> ``{"weight": 0.8}``, each value in [-1, 1]."""
    if items is None:
        return {}
    if isinstance(items, Mapping):
        return {str(k): check_r(v, f"--r {k}") for k, v in items.items()}
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = str(item).partition("=")
        try:
            number = float(value)
        except ValueError:
            number = None
        if not sep or not name.strip() or number is None:
            raise ValueError(f"--r expects NAME=VALUE with VALUE in [-1, 1], got {item!r}")
        out[name.strip()] = check_r(number, f"--r {name.strip()}")
    return out


def sweep_plan(
    loaded: LoadedModel,
    attributes: Sequence[str],
    steps: int,
    count: int,
    fixed: Mapping[str, float],
    random_r: bool,
    seed: int,
) -> tuple[torch.Tensor, list[int], list[str], list[str], int, int]:
    """Which (z, r) each mesh gets, its file stem, its label and the grid shape.

    Returns:
        ``(r, z_index, stems, labels, rows, cols)``: r (M, A) float32; mesh m uses z row
        ``z_index[m]``.
    """
    names = loaded.attribute_names
    swept = [loaded.attribute_index(a) for a in attributes]
    for a in fixed:
        loaded.attribute_index(a)
        if a in attributes:
            raise ValueError(f"--r {a} fixes an attribute that --attribute sweeps; drop one")
    base = torch.zeros(count, len(names))
    if random_r:  # the attributes neither swept nor fixed: uniform in [-1, 1], seeded
        draw = torch.rand(count, len(names), generator=torch.Generator().manual_seed(seed + 1))
        base = draw * 2 - 1
    for a, v in fixed.items():
        base[:, names.index(a)] = v
    values = torch.linspace(-1, 1, steps)
    rows_r, z_index, stems, labels = [], [], [], []
    if not swept:
        combos: list[tuple[float, ...]] = [()]
        rows, cols = (1, count) if count <= 8 else (-(-count // 8), 8)
    elif len(swept) == 1:
        combos = [(float(v),) for v in values]
        rows, cols = count, steps
    else:  # plane: row = second attribute, column = first
        combos = [(float(a), float(b)) for b in values for a in values]
        rows, cols = count * steps, steps
    in_name = swept or list(range(len(names)))  # unswept: every r value is in the file name
    in_label = swept or (list(range(len(names))) if random_r else [names.index(a) for a in fixed])
    width = len(str(count - 1))
    for zi in range(count):
        for combo in combos:
            r = base[zi].clone()
            for column, value in zip(swept, combo, strict=True):
                r[column] = value
            tags = [r_tag(names[c], float(r[c])) for c in in_name]
            stems.append("-".join([f"{len(stems):03d}", f"z{zi:0{width}d}", *tags]))
            label = " ".join(r_label(names[c], float(r[c])) for c in in_label)
            labels.append(f"#{zi} {label}".strip() if count > 1 else label)
            rows_r.append(r)
            z_index.append(zi)
    return torch.stack(rows_r), z_index, stems, labels, rows, cols


def write_output(
    stage: Path,
    loaded: LoadedModel,
    meshes: Sequence[tuple[np.ndarray, np.ndarray]],
    stems: Sequence[str],
    fmt: str,
    grid: dict[str, Any] | None,
    record: dict[str, Any],
    extra_meshes: Mapping[str, np.ndarray] | None = None,
    size: int = 192,
) -> tuple[list[str], bool]:
    """Write meshes, grid.png and latents.json into the staging folder.

    Args:
        meshes: M generated meshes, each (verts (V, 3), faces (F, 3)).
        grid: ``{"rows", "cols", "cells", "labels"}``; a cell is a mesh index or a key of
            ``extra_meshes`` (e.g. the input mesh of edit, on the model's faces).
        record: latents.json content (its ``meshes[m]["file"]`` are set here).
    """
    from rank3dgan.render import render_grid, save_png

    files = [f"{stem}.{fmt}" for stem in stems]
    for name, (v, f) in zip(files, meshes, strict=True):
        write_mesh(v, f, stage / name, fmt)
    for entry, name in zip(record["meshes"], files, strict=True):
        entry["file"] = name
    drawn = False
    if grid is not None:
        extra = dict(extra_meshes or {})
        faces = getattr(loaded.model, "faces", None)
        cells = [meshes[c] if isinstance(c, int) else (extra[c], faces) for c in grid["cells"]]
        if len(cells) > 64:  # keep a large picture's size reasonable
            size = min(size, 96)
        image = render_grid(
            [v for v, _ in cells],
            [f for _, f in cells],
            rows=grid["rows"],
            cols=grid["cols"],
            labels=grid["labels"],
            size=size,
        )
        save_png(image, stage / "grid.png")
        drawn = True
    record["grid"] = grid
    write_latents(record, stage / "latents.json")
    return files, drawn


def generate(
    checkpoint: str | os.PathLike,
    out: str | os.PathLike,
    attributes: Sequence[str] | None = None,
    steps: int = 7,
    seed: int = 0,
    count: int = 1,
    fixed: Sequence[str] | Mapping[str, float] | None = None,
    random_r: bool = False,
    fmt: str = "obj",
    overwrite: bool = False,
    size: int = 192,
    device: str = "cpu",
) -> GenerateResult:
    """Generate a sweep (or random samples) and write it to the folder ``out``.

    Args:
        checkpoint: a trained checkpoint (``rank3dgan train``).
        out: output folder, written all at once at the end (nothing is left on failure).
        attributes: zero, one (a line) or two (a plane) attributes swept over [-1, 1]; None
            sweeps the model's only attribute (nothing when it has several, or when ``fixed``
            or ``random_r`` sets the values).
        steps: K values per swept attribute (K meshes per z, or K x K).
        seed: seeds z (and ``random_r``).
        count: N codes z.
        fixed: values of other attributes, ``["weight=0.8"]`` or ``{"weight": 0.8}``.
        random_r: draw unswept, unfixed attributes from U(-1, 1) instead of holding them at 0.
        fmt: "obj", "ply" or "glb".
        overwrite: replace a non-empty ``out``.
        size: pixels per view in grid.png.

    Raises:
        ValueError: unknown attribute, r outside [-1, 1], bad counts, missing checkpoint.
        OSError: ``out`` cannot be written.
    """
    fmt = check_format(fmt)
    fixed = parse_fixed(fixed)
    if steps < 2:
        raise ValueError(f"--steps must be >= 2 (the sweep includes -1 and 1), got {steps}")
    if count < 1:
        raise ValueError(f"--count must be >= 1, got {count}")
    loaded = load_model(checkpoint, device)
    if attributes is None:  # sweep the only attribute, unless --r or --random-r sets it
        only = len(loaded.attribute_names) == 1 and not fixed and not random_r
        attributes = loaded.attribute_names if only else ()
    attributes = tuple(attributes)
    if len(attributes) > 2 or len(set(attributes)) != len(attributes):
        raise ValueError(f"--attribute takes one (a line) or two (a plane) names, got {attributes}")
    total = count * steps ** len(attributes)
    if total > MAX_MESHES:
        raise ValueError(
            f"{total} meshes requested (count {count} x steps {steps}^{len(attributes)}); "
            f"at most {MAX_MESHES} per call: lower --steps or --count"
        )
    r, z_index, stems, labels, rows, cols = sweep_plan(
        loaded, attributes, steps, count, fixed, random_r, seed
    )
    with staged_dir(out, overwrite) as stage:
        z = loaded.model.sample_latents(count, seed=seed)  # (N, latent_dim)
        meshes = loaded.mesh_list(z[z_index], r.to(z.device))
        record = latents_record(
            loaded,
            "generate",
            z,
            r,
            stems,
            fmt,
            seed,
            {
                "z_index": z_index,
                "swept": list(attributes),
                "steps": steps,
                "count": count,
                "fixed": fixed,
                "random_r": random_r,
            },
        )
        grid = {"rows": rows, "cols": cols, "cells": list(range(len(stems))), "labels": labels}
        files, drawn = write_output(stage, loaded, meshes, stems, fmt, grid, record, size=size)
    return GenerateResult.folder(out, files, drawn, _stacked(meshes, loaded))


def _stacked(meshes: Sequence[tuple[np.ndarray, np.ndarray]], loaded: LoadedModel):  # noqa: ANN202
    """(M, V, 3) of meshes on the template's faces; None for a model of its own topology."""
    return np.stack([v for v, _ in meshes]) if loaded.fixed_topology and meshes else None


def regenerate_to(
    latents: str | os.PathLike,
    out: str | os.PathLike,
    checkpoint: str | os.PathLike | None = None,
    fmt: str | None = None,
    overwrite: bool = False,
    size: int = 192,
    device: str = "cpu",
) -> GenerateResult:
    """Rebuild the meshes of a latents.json into the folder ``out`` (bit for bit on CPU).

    Writes the meshes under their recorded names (``fmt`` may change the format), the same
    latents.json, and grid.png when every cell of the recorded grid is a generated mesh (an
    edit's grid shows its input mesh, which latents.json does not hold).
    """
    loaded, record, meshes = regenerate(latents, checkpoint, device)
    fmt = check_format(fmt or record.get("mesh_format", "obj"))
    stems = [Path(m["file"]).stem for m in record["meshes"]]
    grid = record.get("grid")
    if grid is not None and not all(isinstance(c, int) for c in grid["cells"]):
        grid = None
    record = dict(record, mesh_format=fmt, checkpoint=str(loaded.path))
    with staged_dir(out, overwrite) as stage:
        files, drawn = write_output(stage, loaded, meshes, stems, fmt, grid, record, size=size)
    return GenerateResult.folder(out, files, drawn, _stacked(meshes, loaded))
