"""Propose a chart structure for meshes of a new topology (``rank3dgan structure propose``).

Sphere (closed genus 0): landmarks by farthest-point sampling along mesh edges, starting from
the vertex farthest from the centroid, so the first ones sit at the extremities. Candidate
triplets are chains a - c - b of landmarks whose geodesic Voronoi regions touch (c, the middle,
is the pi-cone, docs/charts.md); they are chosen greedily to raise the worst chart density, since
a vertex that no chart spreads out is lost below the grid. Where no candidate reaches a region
(a thin protrusion such as a finger), its least spread vertex farthest from every landmark
becomes a new landmark and the search goes on. A disk gets one quadruplet of boundary vertices
a quarter of the boundary apart.

The result must pass the checks of ``rank3dgan charts roundtrip``: no flipped triangle, every
vertex covered, rigid landmark equations; otherwise a `StructureError` says which failed.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from rank3dgan.charts.multichart import count_flips
from rank3dgan.charts.roundtrip import COVERAGE_DENSITY, TINY_DENSITY, roundtrip
from rank3dgan.charts.structure import ChartStructure, StructureError
from rank3dgan.data.meshops import edge_graph
from rank3dgan.data.user_structure import structure_record, write_structure_json
from rank3dgan.geometry.flatten import MeshFlattener
from rank3dgan.geometry.mesh import MeshError, boundary_half_edges, boundary_loops, validate_mesh
from rank3dgan.geometry.operators import chart_density, vertex_ring_areas

SPREAD_TARGET = 0.3
"""Chart density past which the greedy choice counts a vertex as well spread."""
COVER_TARGET = TINY_DENSITY
"""Density every vertex must reach in some chart before landmarks stop being added (above the
check's `COVERAGE_DENSITY`, for a margin)."""
MIN_GAIN = 1e-6
"""Smallest gain of the area-weighted log density for which the greedy choice adds a chart."""


@dataclass(frozen=True)
class Proposal:
    """A proposed structure and the checks it passed."""

    structure: ChartStructure
    """Named landmarks (``l0``, ``l1``, ... or ``corner0`` .. ``corner3``) and charts."""
    report: dict
    """`rank3dgan.charts.roundtrip.roundtrip` of the mesh through the structure."""


def mesh_kind(verts: np.ndarray, faces: np.ndarray, name: str = "mesh") -> str:
    """``"sphere"`` (closed genus 0) or ``"disk"`` (one boundary loop), checked.

    Raises:
        MeshError: neither (open with several holes, handles, several pieces, non-manifold).
    """
    kind = "disk" if len(boundary_half_edges(np.asarray(faces))[0]) else "sphere"
    validate_mesh(np.asarray(verts, np.float64), np.asarray(faces, np.int64), kind, name)
    return kind


def farthest_points(graph, start: int, count: int) -> tuple[list[int], np.ndarray]:
    """Farthest-point sampling along mesh edges.

    Args:
        graph: (V, V) sparse edge lengths.
        start: the first point.
        count: L, how many points (fewer if the mesh has fewer vertices).

    Returns:
        The L vertex ids and their (L, V) distances along edges.
    """
    points, rows = [start], [dijkstra(graph, indices=start)]
    nearest = rows[0]
    while len(points) < count and nearest.max() > 0:
        points.append(int(np.argmax(nearest)))
        rows.append(dijkstra(graph, indices=points[-1]))
        nearest = np.minimum(nearest, rows[-1])
    return points, np.stack(rows)


def chain_triplets(distances: np.ndarray, faces: np.ndarray) -> list[tuple[int, int, int]]:
    """Candidate triplets (a, b, c) of landmark indices: a and b both touch c's region.

    Args:
        distances: (L, V) distance of every vertex from every landmark.
        faces: (F, 3).

    Returns:
        Triplets of indices into the landmarks, c (the middle) last, sorted.
    """
    region = np.argmin(distances, axis=0)  # (V,) nearest landmark
    edges = region[np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])]
    edges = np.unique(np.sort(edges[edges[:, 0] != edges[:, 1]], axis=1), axis=0)  # (E', 2)
    neighbours: dict[int, set[int]] = {}
    for a, b in edges.tolist():
        neighbours.setdefault(a, set()).add(b)
        neighbours.setdefault(b, set()).add(a)
    return sorted(
        (a, b, c)
        for c, around in neighbours.items()
        for a, b in itertools.combinations(sorted(around), 2)
    )


class _Charts:
    """Densities of candidate sphere charts of one mesh, each flattened once."""

    def __init__(self, verts: np.ndarray, faces: np.ndarray, name: str) -> None:
        self.verts, self.name = verts, name
        self.flattener = MeshFlattener(faces, len(verts))
        self.faces = self.flattener.faces
        self.density: dict[tuple[int, int, int], np.ndarray | None] = {}

    def add(self, cones: tuple[int, int, int]) -> None:
        """Flatten a triplet of vertex ids; one that cannot be cut or flips is kept as None."""
        if cones in self.density:
            return
        try:
            flat = self.flattener.flatten_sphere(self.verts, cones, self.name)
        except MeshError:
            self.density[cones] = None
            return
        ok = count_flips(flat, self.verts)[0] == 0
        self.density[cones] = chart_density(self.verts, self.faces, [flat])[0] if ok else None

    def usable(self) -> list[tuple[int, int, int]]:
        return [c for c, d in self.density.items() if d is not None]


def _spread(best: np.ndarray, area: np.ndarray) -> float:
    """Area-weighted log density, each vertex capped at `SPREAD_TARGET`."""
    return float((area * np.log(np.clip(best, 1e-12, SPREAD_TARGET))).sum())


def _choose(charts: _Charts, chosen: list, area: np.ndarray) -> np.ndarray:
    """Add charts greedily (in place) while they raise `_spread`; returns the best density."""
    best = np.max([charts.density[c] for c in chosen], axis=0) if chosen else np.zeros(len(area))
    while True:
        base = _spread(best, area)
        gains = {c: _spread(np.maximum(best, charts.density[c]), area) - base
                 for c in charts.usable() if c not in chosen}  # fmt: skip
        if not gains:
            return best
        c = max(gains, key=gains.get)
        if gains[c] <= MIN_GAIN:
            return best
        chosen.append(c)
        best = np.maximum(best, charts.density[c])
        if (best >= SPREAD_TARGET).all():
            return best


def _use_every_landmark(charts: _Charts, chosen: list, landmarks: list, area: np.ndarray) -> None:
    """Add charts (in place) until every landmark is a cone of one: most new cones first, then
    the most `_spread` gained."""
    best = np.max([charts.density[c] for c in chosen], axis=0)
    while True:
        unused = set(landmarks) - {v for t in chosen for v in t}
        options = [c for c in charts.usable() if c not in chosen and unused & set(c)]
        if not options:
            return
        base = _spread(best, area)
        c = max(
            options,
            key=lambda c: (
                len(unused & set(c)),
                _spread(np.maximum(best, charts.density[c]), area) - base,
            ),
        )
        chosen.append(c)
        best = np.maximum(best, charts.density[c])


def _make_rigid(charts: _Charts, chosen: list, verts: np.ndarray) -> None:
    """Add charts (in place) until the landmark equations fix every chart's scale and shift."""

    def deficit(triplets: list) -> int:
        ids = sorted({v for t in triplets for v in t})
        index = {v: k for k, v in enumerate(ids)}
        s = ChartStructure(tuple(ids), tuple(tuple(index[v] for v in t) for t in triplets))
        rank, full = s.rigidity_rank(verts)
        return full - rank

    current = deficit(chosen)
    while current > 0:
        options = {c: deficit([*chosen, c]) for c in charts.usable() if c not in chosen}
        c = min(options, key=options.get, default=None)
        if c is None or options[c] >= current:
            raise StructureError(
                f"{charts.name}: the proposed charts cannot be tied together (rigidity deficit"
                f" {current}); try more landmarks (--landmarks) or another --seed"
            )
        chosen.append(c)
        current = options[c]


def propose_sphere(
    verts: np.ndarray,
    faces: np.ndarray,
    n_landmarks: int = 8,
    seed: int | None = None,
    max_landmarks: int = 64,
    name: str = "mesh",
) -> ChartStructure:
    """Landmarks and triplets for a closed genus-0 mesh (see the module docstring).

    Args:
        verts: (V, 3).
        faces: (F, 3), closed genus 0.
        n_landmarks: landmarks placed by farthest-point sampling before any is added for
            coverage (at least 3).
        seed: None starts from the vertex farthest from the centroid; a seed starts from the
            vertex farthest along edges from a random one, for another proposal.
        max_landmarks: stop adding landmarks for coverage past this many.
        name: used in error messages.

    Returns:
        The structure, its landmarks named ``l0``, ``l1``, ... in the order they were placed.

    Raises:
        StructureError: no structure that spreads every vertex within the landmark budget.
    """
    if n_landmarks < 3:
        raise StructureError(f"a sphere structure needs at least 3 landmarks, got {n_landmarks}")
    graph = edge_graph(verts, faces)
    if seed is None:
        start = int(np.argmax(np.linalg.norm(verts - verts.mean(axis=0), axis=1)))
    else:
        origin = int(np.random.default_rng(seed).integers(len(verts)))
        start = int(np.argmax(dijkstra(graph, indices=origin)))
    landmarks, distances = farthest_points(graph, start, n_landmarks)
    area = vertex_ring_areas(verts, faces)
    area = area / area.sum()
    charts = _Charts(verts, faces, name)
    chosen: list[tuple[int, int, int]] = []
    while True:
        for a, b, c in chain_triplets(distances, faces):
            charts.add((landmarks[a], landmarks[b], landmarks[c]))
        best = _choose(charts, chosen, area)
        if chosen and best.min() >= COVER_TARGET:
            break
        far = np.where(best < COVER_TARGET, distances.min(axis=0), -1.0)
        if len(landmarks) >= max_landmarks or far.max() <= 0:
            raise StructureError(
                f"{name}: {len(landmarks)} landmarks leave {int((best < COVER_TARGET).sum())}"
                f" vertices squeezed in every chart (density < {COVER_TARGET}); give more"
                " landmarks (--max-landmarks) or smooth away thin features"
            )
        # The squeezed vertex farthest from every landmark: the tip of what no chart reaches.
        landmarks.append(int(np.argmax(far)))
        distances = np.vstack([distances, dijkstra(graph, indices=landmarks[-1])])
    _use_every_landmark(charts, chosen, landmarks, area)
    _make_rigid(charts, chosen, verts)
    used = [v for v in landmarks if any(v in t for t in chosen)]
    index = {v: k for k, v in enumerate(used)}
    return ChartStructure(
        tuple(used),
        tuple(tuple(index[v] for v in t) for t in chosen),
        tuple(f"l{k}" for k in range(len(used))),
    )


def propose_disk(
    verts: np.ndarray, faces: np.ndarray, seed: int | None = None, name: str = "mesh"
) -> ChartStructure:
    """One quadruplet for a disk: boundary vertices a quarter of the boundary's length apart.

    Args:
        verts: (V, 3).
        faces: (F, 3), one boundary loop.
        seed: None starts at the boundary vertex farthest from the centroid; a seed starts at a
            random boundary vertex.
        name: used in error messages.

    Returns:
        The structure, corners ``corner0`` .. ``corner3`` in boundary order.
    """
    loop = boundary_loops(faces)[0]
    if len(loop) < 4:
        raise StructureError(f"{name}: the boundary has {len(loop)} vertices; a disk chart needs 4")
    if seed is None:
        first = int(np.argmax(np.linalg.norm(verts[loop] - verts.mean(axis=0), axis=1)))
    else:
        first = int(np.random.default_rng(seed).integers(len(loop)))
    loop = np.roll(loop, -first)
    step = np.linalg.norm(verts[np.roll(loop, -1)] - verts[loop], axis=1)  # (B,) edge lengths
    at = np.concatenate([[0.0], np.cumsum(step)[:-1]])  # (B,) arc length of each vertex
    picks = [int(np.argmin(np.abs(at - q * step.sum() / 4))) for q in range(4)]
    if len(set(picks)) < 4:
        picks = [q * len(loop) // 4 for q in range(4)]
    return ChartStructure(
        tuple(int(loop[k]) for k in picks), ((0, 1, 2, 3),), tuple(f"corner{q}" for q in range(4))
    )


def propose_structure(
    verts: np.ndarray,
    faces: np.ndarray,
    n_landmarks: int = 8,
    seed: int | None = None,
    size: int = 64,
    max_landmarks: int = 64,
    name: str = "mesh",
) -> Proposal:
    """A structure for a sphere or disk mesh, checked like ``rank3dgan charts roundtrip``.

    Args:
        verts: (V, 3).
        faces: (F, 3).
        n_landmarks: sphere: landmarks before coverage adds more (a disk always has 4).
        seed: see `propose_sphere`.
        size: chart size n of the round-trip check.
        max_landmarks: sphere: the landmark budget.
        name: used in error messages.

    Raises:
        MeshError: neither a closed genus-0 surface nor a disk.
        StructureError: no structure passes the checks.
    """
    verts = np.asarray(verts, np.float64)
    faces = np.asarray(faces, np.int64)
    if mesh_kind(verts, faces, name) == "disk":
        structure = propose_disk(verts, faces, seed, name)
    else:
        structure = propose_sphere(verts, faces, n_landmarks, seed, max_landmarks, name)
    report = roundtrip(verts, faces, structure, size, name=name)
    failed = [
        text
        for bad, text in (
            (report["flipped_triangles"] > 0, f"{report['flipped_triangles']} flipped triangles"),
            (not report["coverage_ok"], f"{report['uncovered_vertices']} vertices uncovered"
             f" (density < {COVERAGE_DENSITY})"),
            (not report["rigid"], f"rigidity rank {report['rigidity_rank']} of"
             f" {report['rigidity_full_rank']}"),
        )
        if bad
    ]  # fmt: skip
    if failed:
        raise StructureError(
            f"{name}: the proposed structure fails the chart checks ({'; '.join(failed)}); try"
            " more landmarks (--landmarks) or another --seed"
        )
    return Proposal(structure, report)


def principal_frame(verts: np.ndarray) -> np.ndarray:
    """The mesh turned (never mirrored) so its longest extent is +z and its thinnest is y.

    Args:
        verts: (V, 3).

    Returns:
        (V, 3) centred positions in the principal frame: what the picture shows.
    """
    centred = verts - verts.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)  # (3, 3) rows by decreasing spread
    axes = axes[[1, 2, 0]]  # x: middle, y: thinnest (the view direction), z: longest (up)
    axes *= np.sign(axes[np.arange(3), np.abs(axes).argmax(axis=1)])[:, None]  # keep near +xyz
    if np.linalg.det(axes) < 0:
        axes[1] *= -1.0  # a rotation: left stays left
    return centred @ axes.T


def landmark_picture(verts: np.ndarray, faces: np.ndarray, structure: ChartStructure) -> np.ndarray:
    """The mesh from front, back, left and right with its landmarks as named red balls.

    Returns:
        (320, 1280, 3) uint8 RGB.
    """
    from rank3dgan.render import render_marked

    frame = principal_frame(np.asarray(verts, np.float64))
    return render_marked(frame, faces, structure.landmarks, structure.landmark_names)


def propose_structure_file(
    mesh_or_dir: str | Path,
    out: str | Path,
    n_landmarks: int = 8,
    seed: int | None = None,
    png: str | Path | None = None,
    overwrite: bool = False,
    size: int = 64,
    max_landmarks: int = 64,
) -> dict[str, Any]:
    """Propose a structure for a mesh (or a folder's first mesh) and write it with a picture.

    Both files are written atomically, the picture first; on any error neither is left
    half-written, and an existing file is replaced only with ``overwrite``.

    Args:
        mesh_or_dir: an OBJ / PLY / OFF mesh, or a folder source's folder (its first mesh by
            name is the template ``prepare`` flattens).
        out: the structure file (``.json``).
        n_landmarks, seed, size, max_landmarks: see `propose_structure`.
        png: the picture (default: `out` with ``.png``).
        overwrite: replace existing files.

    Returns:
        A summary: paths, kind, counts, the checks and, if the meshes have a built-in
        template's topology (so ``prepare`` needs no file), its name.
    """
    from rank3dgan.data.builtin_topology import match_builtin_topology
    from rank3dgan.data.folder_source import mesh_files
    from rank3dgan.geometry.mesh import load_mesh
    from rank3dgan.render import save_png

    source, out = Path(mesh_or_dir), Path(out)
    png = out.with_suffix(".png") if png is None else Path(png)
    if out.suffix.lower() != ".json":
        raise StructureError(f"{out}: a structure file ends in .json (e.g. DIR/structure.json)")
    if png == out or png.suffix.lower() != ".png":
        raise StructureError(f"{png}: the picture must be a .png beside the structure file")
    for path in (out, png):
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists; pass --overwrite to replace it")
        if not path.parent.is_dir():
            raise FileNotFoundError(f"{path}: folder {path.parent} does not exist; create it first")
    mesh_path = mesh_files(source)[0] if source.is_dir() else source
    mesh = load_mesh(mesh_path)
    proposal = propose_structure(
        mesh.verts, mesh.faces, n_landmarks, seed, size, max_landmarks, name=str(mesh_path)
    )
    s, r = proposal.structure, proposal.report
    diagonal = float(np.linalg.norm(mesh.verts.max(axis=0) - mesh.verts.min(axis=0)))
    record = structure_record(
        s,
        mesh=str(mesh_path),
        num_vertices=len(mesh.verts),
        proposed_by=f"rank3dgan structure propose --landmarks {n_landmarks}"
        + ("" if seed is None else f" --seed {seed}"),
        checks={
            "chart_size": r["size"],
            "flipped_triangles": r["flipped_triangles"],
            "uncovered_vertices": r["uncovered_vertices"],
            "rigid": r["rigid"],
            # mesh -> charts -> mesh error as a fraction of the bounding-box diagonal, and
            # in the mesh's own units (the round trip reports mm of a mesh read as metres)
            "roundtrip_mean_over_diagonal": r["mean_mm"] / 1000.0 / diagonal,
            "roundtrip_max_over_diagonal": r["max_mm"] / 1000.0 / diagonal,
            "roundtrip_mean_in_mesh_units": r["mean_mm"] / 1000.0,
        },
    )
    save_png(landmark_picture(mesh.verts, mesh.faces, s), png)
    try:
        write_structure_json(out, record)
    except BaseException:
        png.unlink(missing_ok=True)
        raise
    return {
        "out": str(out),
        "png": str(png),
        "mesh": str(mesh_path),
        "kind": s.kind,
        "landmarks": len(s.landmarks),
        "charts": s.n_charts,
        "flipped_triangles": r["flipped_triangles"],
        "uncovered_vertices": r["uncovered_vertices"],
        "rigid": r["rigid"],
        "roundtrip_mean_fraction": r["mean_mm"] / 1000.0 / diagonal,
        "builtin_topology": match_builtin_topology(len(mesh.verts), mesh.faces),
    }
