"""``rank3dgan edit`` and ``rank3dgan transfer`` (paper §5, applications): a real mesh is
encoded by E to (z*, r*) and regenerated with another r.

    edit(CKPT, "body.obj", "out/edit", attribute="weight")          # reconstruction + 2 sweeps
    edit(CKPT, "body.obj", "out/heavier.obj", attribute="weight", to=0.8)
    transfer(CKPT, "heavy.obj", "slim.obj", "out/slim-as-heavy.obj", attribute="weight")

Input meshes must be in the template's vertex correspondence, in metres, in the template frame
(``rank3dgan.apps.meshio.check_correspondence``).

A model on the real data's quantile scale (a scorer and a quantile calibration; models trained
or ``rank3dgan calibrate``-d with a scorer) reads r* as the mesh's position on that
scale, ``2 quantile - 1``; ``edit --to R`` searches G's r for the mesh at quantile (R + 1) / 2,
and ``transfer`` for the target whose score is the reference's (:mod:`rank3dgan.trained.editing`);
both report the measured positions before and after. Older models and the baselines encode r*
with E (not clipped; sweeps and transfers clip it to [-1, 1] and report the raw value).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from rank3dgan.apps.generate import GenerateResult, r_label, r_tag, write_output
from rank3dgan.apps.latents import LoadedModel, check_r, latents_record, load_model
from rank3dgan.apps.meshio import (
    check_correspondence,
    check_format,
    check_writable_file,
    format_of,
    read_mesh,
    staged_dir,
    write_mesh,
)
from rank3dgan.trained.editing import edit_to, transfer_attribute


def read_input_mesh(loaded: LoadedModel, path: str | os.PathLike, units: str = "m") -> np.ndarray:
    """(V, 3) float32 metres of an input mesh in the model template's correspondence.

    Raises:
        MeshError: unreadable file, another topology, unit or frame (the message says which).
    """
    verts, faces = read_mesh(path)
    model = loaded.model
    return check_correspondence(verts, faces, model.template_verts, model.faces, str(path), units)


def encode(loaded: LoadedModel, verts: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """E of one mesh (V, 3): z* (1, latent_dim) and r* (1, A), float32 (r* not clipped)."""
    z, r = loaded.model.encode(torch.from_numpy(verts)[None])
    return z.float(), r.float()


def edit(
    checkpoint: str | os.PathLike,
    mesh: str | os.PathLike,
    out: str | os.PathLike,
    attribute: str | None = None,
    steps: int = 5,
    to: float | None = None,
    fmt: str | None = None,
    units: str = "m",
    overwrite: bool = False,
    size: int = 192,
    device: str = "cpu",
) -> GenerateResult:
    """Encode a mesh and regenerate it with one attribute changed.

    Without ``to``, the folder ``out`` gets ``reconstruction`` G(z*, r*), the sweeps
    ``down-*`` (r from -1 to r*) and ``up-*`` (r* to 1), grid.png (input and reconstruction,
    then the two sweeps) and latents.json. With ``to``, one mesh G(z*, r* with the attribute
    set to ``to``): written to ``out`` itself when it ends in .obj/.ply/.glb, else into the
    folder ``out`` beside latents.json and a two-cell grid.png (input, edited).

    Args:
        attribute: the attribute edited (default: the model's only one); the others keep r*.
        steps: meshes per sweep (each includes its end points).
        to: the new value in [-1, 1].
        fmt: mesh format (default: ``out``'s suffix, else obj).
        units: the input mesh's length unit.

    Raises:
        ValueError: unknown attribute, ``to`` outside [-1, 1], wrong mesh topology / units.
        OSError: ``out`` cannot be written.
    """
    single_file = to is not None and format_of(out) is not None
    fmt = check_format(fmt or format_of(out) or "obj")
    if to is not None:
        to = check_r(to, "--to")
    elif steps < 2:
        raise ValueError(f"--steps must be >= 2 (each sweep includes its ends), got {steps}")
    if single_file:
        check_writable_file(out, overwrite)
    loaded = load_model(checkpoint, device)
    loaded.require_correspondence("edit")
    column = loaded.default_attribute(attribute)
    name = loaded.attribute_names[column]
    verts_in = read_input_mesh(loaded, mesh, units)
    z, r_star = encode(loaded, verts_in)
    raw = float(r_star[0, column])
    info = {"r_encoded": raw}
    if to is not None:
        out_verts, info = edit_to(loaded.model, torch.from_numpy(verts_in), column, to, (z, r_star))
    start = float(np.clip(raw, -1.0, 1.0))
    info.update(
        attribute=name,
        r_start=start,
        r_encoded_all=dict(zip(loaded.attribute_names, r_star[0].tolist(), strict=True)),
    )
    model = loaded.model
    if to is None and getattr(model, "on_quantile_scale", False):
        info["position_before"] = float(
            model.scorer.position(torch.from_numpy(verts_in)[None])[0, column]
        )

    if to is not None:
        r = r_star.clone()
        r[0, column] = info["r_applied"]
        verts = out_verts[None].cpu().numpy()
        info["r_to"] = to
        if single_file:
            path = write_mesh(verts[0], loaded.model.faces, out, fmt)
            return GenerateResult(out=Path(out), files=[path], verts=verts, info=info)
        stems = [f"edited-{r_tag(name, to)}"]
        grid = _edited_grid(name, raw, to)
    else:
        r, verts, stems, grid = _sweeps(loaded, z, r_star, column, raw, start, steps)
    record = latents_record(
        loaded,
        "edit",
        z,
        r,
        stems,
        fmt,
        None,
        {"z_index": [0] * len(stems), "input": str(mesh), **info},
    )
    with staged_dir(out, overwrite) as stage:
        meshes = [(v, loaded.model.faces) for v in verts]
        files, drawn = write_output(
            stage, loaded, meshes, stems, fmt, grid, record, {"input": verts_in}, size
        )
    return GenerateResult.folder(out, files, drawn, verts, info)


def _edited_grid(name: str, raw: float, to: float) -> dict:
    """grid.png of ``edit --to`` into a folder: the input, then the edited mesh."""
    return {
        "rows": 1,
        "cols": 2,
        "cells": ["input", 0],
        "labels": [f"input (encoded {r_label(name, raw)})", f"edited {r_label(name, to)}"],
    }


def _sweeps(
    loaded: LoadedModel,
    z: torch.Tensor,
    r_star: torch.Tensor,
    column: int,
    raw: float,
    start: float,
    steps: int,
) -> tuple[torch.Tensor, np.ndarray, list[str], dict]:
    """The reconstruction and the two sweeps of ``edit`` without ``to``.

    Args:
        z: (1, latent_dim) z*; r_star: (1, A) r* (raw); column: the attribute swept.
        raw: r*[column] as encoded; start: it clipped to [-1, 1], where both sweeps meet.
        steps: K, meshes per sweep.

    Returns:
        r (1 + 2K, A), the meshes (1 + 2K, V, 3), their file stems and the grid.png layout.
    """
    name = loaded.attribute_names[column]
    down = torch.linspace(-1.0, start, steps)
    up = torch.linspace(start, 1.0, steps)
    # (1 + 2K, A): the reconstruction G(E(x)) with the raw r*, then the sweeps
    r = r_star.repeat(1 + 2 * steps, 1)
    r[1 : 1 + steps, column] = down
    r[1 + steps :, column] = up
    verts = loaded.meshes(z.expand(len(r), -1), r)
    stems = ["reconstruction"]
    stems += [f"down-{k:02d}-{r_tag(name, float(v))}" for k, v in enumerate(down)]
    stems += [f"up-{k:02d}-{r_tag(name, float(v))}" for k, v in enumerate(up)]
    labels = [f"input (encoded {r_label(name, raw)})"]
    labels += [r_label(name, float(v)) for v in down]
    labels += [f"reconstruction ({r_label(name, raw)})"]
    labels += [r_label(name, float(v)) for v in up]
    cells = ["input", *range(1, 1 + steps), 0, *range(1 + steps, 1 + 2 * steps)]
    grid = {"rows": 2, "cols": steps + 1, "cells": cells, "labels": labels}
    return r, verts, stems, grid


def transfer(
    checkpoint: str | os.PathLike,
    reference: str | os.PathLike,
    target: str | os.PathLike,
    out: str | os.PathLike,
    attribute: str | None = None,
    fmt: str | None = None,
    units: str = "m",
    device: str = "cpu",
    overwrite: bool = False,
) -> GenerateResult:
    """Give the target mesh the reference mesh's value of one attribute: G(z_target, r) with
    r = the target's encoded r, the attribute replaced by the reference's (clipped to [-1, 1]);
    on the quantile scale, by the r at which the output scores as the reference does.

    Args:
        out: the output mesh file (written atomically); its suffix picks the format unless
            ``fmt`` is given.
        overwrite: replace an existing ``out`` (refused otherwise, as ``edit`` and
            ``generate`` refuse theirs).

    Raises:
        ValueError: unknown attribute, wrong mesh topology / units, no format.
        OSError: ``out`` cannot be written, or exists without ``overwrite``.
    """
    fmt = check_format(fmt) if fmt else format_of(out)
    if fmt is None:
        raise ValueError(f"{out}: end the output name with .obj, .ply or .glb (or pass --format)")
    check_writable_file(out, overwrite)
    loaded = load_model(checkpoint, device)
    loaded.require_correspondence("transfer")
    column = loaded.default_attribute(attribute)
    name = loaded.attribute_names[column]
    ref_verts = torch.from_numpy(read_input_mesh(loaded, reference, units))
    tgt_verts = torch.from_numpy(read_input_mesh(loaded, target, units))
    out_verts, info = transfer_attribute(loaded.model, ref_verts, tgt_verts, column)
    verts = out_verts[None].cpu().numpy()
    path = write_mesh(verts[0], loaded.model.faces, out, fmt)
    info = {"attribute": name, **info}
    return GenerateResult(out=path, files=[path], verts=verts, info=info)
