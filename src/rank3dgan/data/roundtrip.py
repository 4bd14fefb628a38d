"""Round-trip reports of mesh files and dataset directories (``rank3dgan charts roundtrip``).

They sit in the data layer, above the charts, because they need what only data knows: the
built-in templates' shipped structures and the dataset directory format.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rank3dgan.charts.multichart import build_chart_operators
from rank3dgan.charts.roundtrip import UNITS_TO_MM, roundtrip
from rank3dgan.charts.structure import ChartStructure, StructureError
from rank3dgan.data.builtin_topology import builtin_template, match_builtin_topology
from rank3dgan.data.dataset import load_dataset
from rank3dgan.geometry.mesh import load_mesh


def builtin_structure(faces: np.ndarray, n_verts: int | None = None) -> ChartStructure | None:
    """The shipped structure of the built-in template with exactly these faces, if any.

    Args:
        faces: shape (F, 3).
        n_verts: V (default: the highest vertex id in the faces + 1).

    Returns:
        The structure of the matching anny template, or None.
    """
    n_verts = int(faces.max()) + 1 if n_verts is None else n_verts
    name = match_builtin_topology(n_verts, faces)
    return None if name is None else builtin_template(name).structure


def roundtrip_file(
    mesh_path: str | Path,
    structure: ChartStructure | None,
    size: int,
    units: str = "m",
    solver: str = "auto",
) -> dict:
    """Round-trip report of a mesh file (see :func:`rank3dgan.charts.roundtrip.roundtrip`).

    Without a structure, a mesh with the faces of a built-in anny template (``anny-body``,
    ``anny-body-lite``, ``anny-face``) uses that template's shipped landmarks and triplets.
    """
    mesh = load_mesh(mesh_path)
    if structure is None:
        structure = builtin_structure(mesh.faces, len(mesh.verts))
        if structure is None:
            raise StructureError(
                f"{mesh.name}: give the chart structure: --landmarks VERTEX_ID ... and --triplets"
                " a,b,c ... (only meshes with the faces of a built-in anny template have one)"
            )
    return roundtrip(mesh.verts, mesh.faces, structure, size, units, solver, name=mesh.name)


def roundtrip_dataset(
    data_dir: str | Path,
    size: int | None = None,
    count: int = 16,
    flatten: str = "template",
    units: str = "m",
    solver: str = "auto",
    seed: int = 0,
) -> dict:
    """Round-trip errors over meshes of a dataset directory.

    ``flatten="template"`` measures what training and generation use: charts ``W @ verts``
    through the template's flattening and the lift ``L`` of that same flattening.
    ``flatten="per-mesh"`` flattens every mesh itself (the best the charts can do).

    Args:
        data_dir: a dataset made by ``rank3dgan prepare``.
        size: grid size (default: the dataset's chart size).
        count: number of meshes, drawn without replacement (all if fewer).
        flatten: ``"template"`` or ``"per-mesh"``.
        units: the meshes' unit (datasets are in metres).
        solver: sparse backend.
        seed: which meshes are drawn.

    Returns:
        A JSON-friendly dict with the error statistics over all vertices of all drawn meshes
        (``mean_mm``, ``median_mm``, ``p99_mm``, ``max_mm``), the per-mesh mean range, flips and
        coverage of the template flattening, and timings.
    """
    if flatten not in ("template", "per-mesh"):
        raise ValueError(f"--flatten must be 'template' or 'per-mesh', got {flatten!r}")
    start = time.perf_counter()
    ds = load_dataset(data_dir)
    size = ds.chart_size if size is None else size
    rng = np.random.default_rng(seed)
    ids = np.sort(rng.choice(len(ds), size=min(count, len(ds)), replace=False))
    verts = np.asarray(ds.verts[ids], dtype=np.float64)
    template = build_chart_operators(ds.template_verts, ds.faces, ds.structure, size, solver)
    errors, per_mesh = [], []
    for v in verts:
        ops = template
        if flatten == "per-mesh":
            ops = build_chart_operators(v, ds.faces, ds.structure, size, solver)
        e = np.linalg.norm(ops.reconstruct(ops.sample(v)) - v, axis=1) * UNITS_TO_MM[units]
        errors.append(e)
        per_mesh.append(float(e.mean()))
    error = np.concatenate(errors)
    return {
        "data": str(data_dir),
        "flatten": flatten,
        "size": int(size),
        "meshes": int(len(ids)),
        "n_verts": int(ds.template_verts.shape[0]),
        "n_charts": ds.structure.n_charts,
        "mean_mm": float(error.mean()),
        "median_mm": float(np.median(error)),
        "p99_mm": float(np.percentile(error, 99)),
        "max_mm": float(error.max()),
        "per_mesh_mean_mm": [min(per_mesh), max(per_mesh)],
        "flipped_triangles": int(sum(f[0] for f in template.flips)),
        "flipped_triangles_all": int(sum(f[1] for f in template.flips)),
        "coverage_ok": bool((template.density.max(axis=0) >= 0.01).all()),
        "seconds": time.perf_counter() - start,
    }
