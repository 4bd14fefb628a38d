"""Round trip mesh -> charts -> mesh: the accuracy check of the geometry core.

The mesh is flattened per chart, sampled on the grid (W), lifted back (L, tau blend, exact cone
vertices) and compared with itself vertex by vertex.
"""

from __future__ import annotations

import time

import numpy as np

from rank3dgan.charts.multichart import build_chart_operators
from rank3dgan.charts.structure import ChartStructure

UNITS_TO_MM = {"m": 1000.0, "dm": 100.0, "cm": 10.0, "mm": 1.0}
COVERAGE_DENSITY = 0.01
TINY_DENSITY = 0.05


def roundtrip(
    verts: np.ndarray,
    faces: np.ndarray,
    structure: ChartStructure,
    size: int,
    units: str = "m",
    solver: str = "auto",
    coverage_density: float = COVERAGE_DENSITY,
    name: str = "mesh",
) -> dict:
    """Measure the round-trip error of a mesh through its own charts.

    Args:
        verts: shape (V, 3), in ``units``.
        faces: shape (F, 3).
        structure: landmarks and charts.
        size: grid size n.
        units: the mesh's length unit (``m``, ``dm``, ``cm``, ``mm``); errors are in mm.
        solver: sparse backend.
        coverage_density: a vertex is covered when its best chart's relative density rho is at
            least this (1 = uniform spread).
        name: used in error messages.

    Returns:
        A JSON-friendly dict: ``mean_mm``, ``median_mm``, ``p99_mm``, ``max_mm``,
        ``flipped_triangles`` (above the density threshold), ``flipped_triangles_all``,
        ``coverage_ok``, ``uncovered_vertices``, ``tiny_density_fraction``, ``rigidity_rank``,
        ``rigidity_full_rank``, ``seconds`` and per-phase timings, and sizes.
    """
    if units not in UNITS_TO_MM:
        raise ValueError(f"unknown unit {units!r}; expected one of {', '.join(UNITS_TO_MM)}")
    start = time.perf_counter()
    verts = np.asarray(verts, dtype=np.float64)
    ops = build_chart_operators(verts, faces, structure, size, solver, name=name)
    charts = ops.sample(verts)
    rebuilt = ops.reconstruct(charts)
    seconds = time.perf_counter() - start
    error = np.linalg.norm(rebuilt - verts, axis=1) * UNITS_TO_MM[units]
    best = ops.density.max(axis=0)
    rank, full = structure.rigidity_rank(verts)
    return {
        "mesh": name,
        "n_verts": int(len(verts)),
        "n_faces": int(len(faces)),
        "n_charts": structure.n_charts,
        "kind": structure.kind,
        "size": int(size),
        "mean_mm": float(error.mean()),
        "median_mm": float(np.median(error)),
        "p99_mm": float(np.percentile(error, 99)),
        "max_mm": float(error.max()),
        "flipped_triangles": int(sum(f[0] for f in ops.flips)),
        "flipped_triangles_all": int(sum(f[1] for f in ops.flips)),
        "coverage_ok": bool((best >= coverage_density).all()),
        "uncovered_vertices": int((best < coverage_density).sum()),
        "tiny_density_fraction": float((best < TINY_DENSITY).mean()),
        "rigidity_rank": rank,
        "rigidity_full_rank": full,
        "rigid": rank == full,
        "solver": ops.solver,
        "seconds": seconds,
        "seconds_flatten": ops.timings["flatten"],
        "seconds_sample": ops.timings["sample"],
        "seconds_lift": ops.timings["lift"],
    }
