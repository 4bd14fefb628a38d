"""Mesh <-> multi-chart tensor: flatten every chart of a structure, build W and L.

:class:`ChartOperators` holds the operators of one template (mesh connectivity + rest shape)
and is what training, generation and the CLI use. :func:`build_chart_operators` is the one call
that makes them, and :func:`template_operators` the same call remembered per process (a dataset,
its run and its checkpoint share one template: flattening anny-body's 26 charts takes seconds);
:func:`mesh_charts` samples a mesh through its own flattening (meshes not in correspondence with
a template).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from rank3dgan.charts import operator_cache
from rank3dgan.charts.structure import ChartStructure, StructureError
from rank3dgan.geometry.flatten import Flattening, MeshFlattener
from rank3dgan.geometry.mesh import boundary_loops, validate_landmarks, validate_mesh
from rank3dgan.geometry.operators import (
    DEFAULT_TAU_POWER,
    apply_lift,
    apply_sampling,
    chart_density,
    lift_matrix,
    sampling_matrix,
)
from rank3dgan.geometry.sparse_solve import cholmod_available

DENSITY_THRESHOLD = 1e-12


def check_size(size: int) -> int:
    """Chart sizes must be even (cones sit on pixel n/2) and at least 4."""
    if int(size) != size or size < 4 or size % 2:
        raise StructureError(f"chart size must be an even integer >= 4 (e.g. 64), got {size}")
    return int(size)


def validate_for_structure(
    verts: np.ndarray, faces: np.ndarray, structure: ChartStructure, name: str = "mesh"
) -> None:
    """Check that the mesh's topology and landmarks suit the structure (raises MeshError)."""
    validate_mesh(verts, faces, structure.kind, name)
    boundary = None
    if structure.kind == "disk":
        boundary = boundary_loops(faces)[0]
    validate_landmarks(structure.landmarks, len(verts), name, boundary)


def flatten_structure(
    verts: np.ndarray,
    structure: ChartStructure,
    flattener: MeshFlattener,
    name: str = "mesh",
) -> list[Flattening]:
    """Flatten every chart of the structure.

    Args:
        verts: shape (V, 3).
        structure: landmarks and charts.
        flattener: a flattener for the mesh's faces (caches analysis across meshes).
        name: used in error messages.

    Returns:
        K flattenings.
    """
    flats = []
    for k in range(structure.n_charts):
        cones = structure.cones(k)
        if structure.kind == "disk":
            flats.append(flattener.flatten_disk(verts, cones, name))
        else:
            flats.append(flattener.flatten_sphere(verts, cones, name))
    return flats


def count_flips(
    flat: Flattening, verts: np.ndarray, threshold: float = DENSITY_THRESHOLD
) -> tuple[int, int]:
    """Flipped triangles (signed flat area against the chart's orientation).

    Returns:
        ``(above, total)``: flips where the face's flat/3-D density exceeds ``threshold``
        (below it, faces are round-off far below a pixel), and all flips.
    """
    signed = flat.signed_areas()
    orientation = 1.0 if signed.sum() >= 0 else -1.0
    flipped = signed * orientation <= 0
    faces = flat.faces
    p0, p1, p2 = (verts[faces[:, k]] for k in range(3))
    area3d = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    density = (np.abs(signed) / 4.0) / (area3d / area3d.sum())
    return int((flipped & (density > threshold)).sum()), int(flipped.sum())


@dataclass(frozen=True)
class ChartOperators:
    """Sampling and lift operators of one template.

    Attributes:
        structure: landmarks and charts.
        size: grid size n.
        sampling: W, sparse (K n^2, V).
        lift: L, sparse (V, K n^2), exact at every vertex (real meshes).
        lift_generated: L with cone vertices replaced by their 1-ring mean (generated charts).
        density: relative flat density rho per chart and vertex, shape (K, V).
        flips: per chart ``(above threshold, all)`` flipped-triangle counts.
        solver: the sparse backend that flattened the template.
        timings: seconds spent per phase (``flatten``, ``sample``, ``lift``).
    """

    structure: ChartStructure
    size: int
    sampling: sp.csr_matrix
    lift: sp.csr_matrix
    lift_generated: sp.csr_matrix
    density: np.ndarray
    flips: tuple[tuple[int, int], ...]
    solver: str = "scipy"
    timings: dict = field(default_factory=dict)

    @property
    def n_verts(self) -> int:
        return self.sampling.shape[1]

    def sample(self, verts: np.ndarray) -> np.ndarray:
        """Charts of meshes in correspondence: (V, 3) -> (K, 3, n, n), (B, V, 3) -> (B, ...)."""
        if verts.shape[-2:] != (self.n_verts, 3):
            raise ValueError(
                f"vertices of shape {verts.shape} do not match the template's ({self.n_verts}, 3)"
            )
        return apply_sampling(self.sampling, verts, self.size)

    def reconstruct(self, charts: np.ndarray, generated: bool = False) -> np.ndarray:
        """Meshes from charts: (K, 3, n, n) -> (V, 3), or batched.

        Args:
            charts: raw (un-normalised) charts.
            generated: smooth cone vertices (use for generated charts).
        """
        return apply_lift(self.lift_generated if generated else self.lift, charts)


def build_chart_operators(
    verts: np.ndarray,
    faces: np.ndarray,
    structure: ChartStructure,
    size: int,
    solver: str = "auto",
    flattener: MeshFlattener | None = None,
    name: str = "mesh",
    tau_power: float = DEFAULT_TAU_POWER,
) -> ChartOperators:
    """Flatten a template for every chart of a structure and build W and L.

    Args:
        verts: template vertices, shape (V, 3).
        faces: shape (F, 3).
        structure: landmarks and charts.
        size: grid size n (even).
        solver: sparse backend for flattening.
        flattener: reuse a flattener (and its analysis) of the same connectivity.
        name: used in error messages.
        tau_power: exponent of the chart blending weights in L.

    Returns:
        The operators.
    """
    size = check_size(size)
    verts = np.asarray(verts, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    validate_for_structure(verts, faces, structure, name)
    t0 = time.perf_counter()
    flattener = flattener or MeshFlattener(faces, len(verts), solver)
    flats = flatten_structure(verts, structure, flattener, name)
    t1 = time.perf_counter()
    sampling = sampling_matrix(faces, flats, size, len(verts))
    t2 = time.perf_counter()
    lift = lift_matrix(verts, faces, flats, size, tau_power=tau_power)
    landmarks = np.asarray(structure.landmarks)
    lift_generated = lift_matrix(verts, faces, flats, size, landmarks, tau_power)
    t3 = time.perf_counter()
    return ChartOperators(
        structure=structure,
        size=size,
        sampling=sampling,
        lift=lift,
        lift_generated=lift_generated,
        density=chart_density(verts, faces, flats),
        flips=tuple(count_flips(f, verts) for f in flats),
        solver=flattener.backend,
        timings={"flatten": t1 - t0, "sample": t2 - t1, "lift": t3 - t2},
    )


_TEMPLATE_OPERATORS: OrderedDict[str, ChartOperators] = OrderedDict()
TEMPLATE_CACHE_SIZE = 4
"""Templates whose operators :func:`template_operators` keeps (least recently used dropped)."""


def template_operators(
    verts: np.ndarray, faces: np.ndarray, structure: ChartStructure, size: int
) -> ChartOperators:
    """:func:`build_chart_operators` of a template, remembered per process and kept on disk.

    The key is the template's content (vertices, faces, structure, size), the sparse backend
    and the code that builds operators (:func:`operator_cache.cache_key`), so a call with the
    same template returns the same (read-only by convention) operators without flattening
    again: from this process's memory, else from the project cache's ``operators/`` folder,
    else built and kept there. Args as :func:`build_chart_operators` (default solver and
    blending).
    """
    verts = np.ascontiguousarray(verts, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    backend = "cholmod" if cholmod_available() else "scipy"
    key = operator_cache.cache_key(verts, faces, structure, size, backend)
    if key in _TEMPLATE_OPERATORS:
        _TEMPLATE_OPERATORS.move_to_end(key)
        return _TEMPLATE_OPERATORS[key]
    path = operator_cache.cache_path(key)
    fields = operator_cache.read(path)
    ops = ChartOperators(structure=structure, **fields) if fields else None
    if ops is None:
        ops = build_chart_operators(verts, faces, structure, size, backend)
        operator_cache.write(path, ops)
    _TEMPLATE_OPERATORS[key] = ops
    while len(_TEMPLATE_OPERATORS) > TEMPLATE_CACHE_SIZE:
        _TEMPLATE_OPERATORS.popitem(last=False)
    return ops


def mesh_charts(
    verts: np.ndarray, faces: np.ndarray, structure: ChartStructure, size: int, solver: str = "auto"
) -> np.ndarray:
    """Charts of one mesh through its own flattening: shape (K, 3, n, n), float32."""
    ops = build_chart_operators(verts, faces, structure, size, solver)
    return ops.sample(np.asarray(verts, dtype=np.float64)).astype(np.float32)
