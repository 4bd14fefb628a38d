"""Benchmark the geometry core: flattening, rasterising, W @ verts, lift, round-trip error.

Prints one JSON object. ``--quick`` runs only the 10k-vertex sphere with 2 timing repeats.

    .venv/bin/python benchmarks/charts.py [--quick] [--solver auto|scipy|cholmod]
"""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING

import numpy as np

from common import machine, make_parser

if TYPE_CHECKING:
    from rank3dgan.charts.structure import ChartStructure


def test_sphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Bumpy icosphere stretched 2.5x in x."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions)
    v = np.asarray(mesh.vertices)
    v = v * (1 + 0.1 * np.sin(3 * v[:, [0]]) * np.cos(2 * v[:, [1]])) * np.array([2.5, 1, 1])
    return v, np.asarray(mesh.faces, dtype=np.int64)


def icosahedral_structure(verts: np.ndarray, n_charts: int) -> ChartStructure:
    """12 landmarks at the icosahedron's directions; charts from its faces (rigid)."""
    import trimesh

    from rank3dgan.charts.structure import ChartStructure

    ico = trimesh.creation.icosahedron()
    directions = np.asarray(ico.vertices)
    unit = verts / np.linalg.norm(verts, axis=1, keepdims=True)
    landmarks = [int(np.argmax(unit @ d)) for d in directions]
    return ChartStructure(landmarks, [tuple(int(i) for i in f) for f in ico.faces[:n_charts]])


def subdivisions_name(subdivisions: int) -> str:
    return f"{subdivisions} subdivisions, stretched 2.5x"


def timed(fn, repeats: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def anny_body(n_charts: int) -> tuple[np.ndarray, np.ndarray, ChartStructure]:
    """The built-in 12.4k anny body template with the first ``n_charts`` shipped charts."""
    from rank3dgan.charts.structure import ChartStructure
    from rank3dgan.data import get_source

    template = get_source("anny-body").template()
    s = template.structure
    return template.verts, template.faces, ChartStructure(s.landmarks, s.charts[:n_charts], s.names)


def bench_mesh(mesh: int | str, n_charts: int, n: int, solver: str, repeats: int) -> dict:
    """The timings and round-trip figures of one mesh (a sphere's subdivisions or anny-body)."""
    from rank3dgan.charts.multichart import flatten_structure
    from rank3dgan.charts.roundtrip import roundtrip
    from rank3dgan.geometry.flatten import MeshFlattener
    from rank3dgan.geometry.operators import (
        apply_lift,
        apply_sampling,
        lift_matrix,
        sampling_matrix,
    )
    from rank3dgan.geometry.raster import rasterize

    if mesh == "anny-body":
        verts, faces, structure = anny_body(n_charts)
    else:
        verts, faces = test_sphere(mesh)
        structure = icosahedral_structure(verts, n_charts)
    flattener = MeshFlattener(faces, len(verts), solver)
    t = time.perf_counter()
    flats = flatten_structure(verts, structure, flattener)  # includes the one-time analysis
    first_mesh = time.perf_counter() - t
    # A second mesh of the same connectivity reuses the analysis.
    other = verts * 1.01
    per_mesh, _ = timed(lambda: flatten_structure(other, structure, flattener), repeats)
    rasterize(flats[0].corners, "sphere", n)  # compile the kernel
    raster, _ = timed(lambda: [rasterize(f.corners, "sphere", n) for f in flats], repeats)
    w = sampling_matrix(faces, flats, n, len(verts))
    x32 = verts.astype(np.float32)
    w32 = w.astype(np.float32)
    apply_per_mesh, _ = timed(lambda: apply_sampling(w32, x32, n), max(repeats, 20))
    batch = np.stack([x32] * 64)
    apply_batch, _ = timed(lambda: apply_sampling(w32, batch, n), repeats)
    lift = lift_matrix(verts, faces, flats, n, smooth_cones=np.asarray(structure.landmarks))
    lift32 = lift.astype(np.float32)
    charts = apply_sampling(w32, batch, n)
    lift_1, _ = timed(lambda: apply_lift(lift32, charts[0]), max(repeats, 20))
    lift_64, _ = timed(lambda: apply_lift(lift32, charts), repeats)
    report = roundtrip(verts, faces, structure, n, solver=solver)
    diag = float(np.linalg.norm(verts.max(0) - verts.min(0)))
    flatten_per_chart = per_mesh / n_charts
    w_per_chart = apply_per_mesh / n_charts
    return {
        "mesh": mesh if isinstance(mesh, str) else f"bumpy icosphere, {subdivisions_name(mesh)}",
        "n_verts": int(len(verts)),
        "n_charts": n_charts,
        "size": n,
        "solver": flattener.backend,
        "flatten_first_mesh_s": first_mesh,
        "flatten_per_mesh_s": per_mesh,
        "flatten_per_chart_ms": 1e3 * flatten_per_chart,
        "raster_per_chart_ms": 1e3 * raster / n_charts,
        "w_apply_per_chart_ms": 1e3 * w_per_chart,
        "w_apply_batch64_per_mesh_ms": 1e3 * apply_batch / 64,
        "speedup_w_vs_flatten_plus_raster": (flatten_per_chart + raster / n_charts) / w_per_chart,
        "lift_batch1_ms": 1e3 * lift_1,
        "lift_batch64_per_mesh_ms": 1e3 * lift_64 / 64,
        "roundtrip_mean_over_diag": report["mean_mm"] / 1000 / diag,
        "roundtrip_max_over_diag": report["max_mm"] / 1000 / diag,
        "roundtrip_flips": report["flipped_triangles"],
        "rigid": report["rigid"],
    }


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--quick", action="store_true", help="10k sphere only, fewer repeats")
    parser.add_argument("--solver", default="auto", choices=("auto", "scipy", "cholmod"))
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument(
        "--anny", action="store_true", help="also the 12.4k anny body (16 shipped charts)"
    )
    args = parser.parse_args()
    from rank3dgan.geometry.raster import HAVE_NUMBA

    repeats = 2 if args.quick else 3
    meshes: list[int | str] = [5] if args.quick else [5, 6]
    if args.anny:
        meshes.append("anny-body")
    results = {
        "machine": machine(),
        "numba": HAVE_NUMBA,
        "meshes": [bench_mesh(m, 16, args.size, args.solver, repeats) for m in meshes],
    }
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
