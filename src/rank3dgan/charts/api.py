"""File-level chart commands: the library function behind ``rank3dgan charts write``.

The round-trip reports, which need the built-in data sources, are in
:mod:`rank3dgan.data.roundtrip`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rank3dgan.atomic import atomic_path
from rank3dgan.charts.multichart import build_chart_operators
from rank3dgan.charts.structure import ChartStructure
from rank3dgan.geometry.mesh import load_mesh


def write_charts(
    mesh_path: str | Path,
    structure: ChartStructure,
    size: int,
    out: str | Path,
    png: str | Path | None = None,
    solver: str = "auto",
) -> dict:
    """Flatten a mesh file into multi-chart tensors and write them as ``.npz``.

    The archive holds ``charts`` (K, 3, n, n) float32 in the mesh's units, ``landmarks`` (P,),
    ``triplets`` (K, 3 or 4), ``kind`` and ``size``.

    Args:
        mesh_path: OBJ, PLY or OFF mesh.
        structure: landmarks and charts.
        size: grid size n.
        out: the ``.npz`` to write (atomically).
        png: also write a false-colour picture of the charts here.
        solver: sparse backend.

    Returns:
        A summary dict (paths, shape, flips, seconds).
    """
    mesh = load_mesh(mesh_path)
    ops = build_chart_operators(mesh.verts, mesh.faces, structure, size, solver, name=mesh.name)
    charts = ops.sample(mesh.verts).astype(np.float32)
    out = Path(out)
    with atomic_path(out, suffix=".npz") as tmp:
        np.savez_compressed(
            tmp,
            charts=charts,
            landmarks=np.asarray(structure.landmarks, dtype=np.int64),
            triplets=np.asarray(structure.charts, dtype=np.int64),
            kind=np.asarray(structure.kind),
            size=np.asarray(size),
        )
    summary = {
        "out": str(out),
        "shape": list(charts.shape),
        "flipped_triangles": int(sum(f[0] for f in ops.flips)),
        "seconds_flatten": ops.timings["flatten"],
    }
    if png is not None:
        from rank3dgan.charts.picture import save_chart_png

        save_chart_png(charts, png, per_chart=True)
        summary["png"] = str(png)
    return summary
