"""Mesh loading and validation (docs/charts.md).

Every check raises :class:`MeshError` with a message that says what is wrong, where, and how to
fix it. The checks are vectorised over faces and edges.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

MESH_SUFFIXES = (".obj", ".ply", ".off")


class MeshError(ValueError):
    """A mesh (or its landmarks) cannot be used for charts; the message names the fix."""


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh.

    Attributes:
        verts: vertex positions, shape (V, 3), float64.
        faces: triangles, shape (F, 3), int64, consistently oriented.
        name: where the mesh came from (a path or a description), used in error messages.
    """

    verts: np.ndarray
    faces: np.ndarray
    name: str = "mesh"


def load_mesh(path: str | Path) -> Mesh:
    """Read an OBJ, PLY or OFF file as a triangle mesh, keeping vertex order.

    Args:
        path: file to read.

    Returns:
        The mesh; vertices are not merged or reordered, so vertex ids (landmarks) stay valid.

    Raises:
        MeshError: the file is missing, has another format, cannot be parsed or is not a
            triangle mesh.
    """
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such file; give the path of an OBJ, PLY or OFF mesh")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(
            f"{path}: unsupported mesh format {path.suffix!r};"
            f" use one of {', '.join(MESH_SUFFIXES)}"
        )
    import trimesh

    try:
        loaded = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshError(f"{path}: could not be read as a mesh ({exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"{path}: holds no triangles; give a triangle mesh")
    verts = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    return Mesh(verts=verts, faces=faces, name=str(path))


def _check_arrays(verts: np.ndarray, faces: np.ndarray, name: str) -> None:
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise MeshError(f"{name}: vertices must have shape (V, 3), got {verts.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(
            f"{name}: faces must be triangles of shape (F, 3), got {faces.shape}; triangulate it"
        )
    if not np.isfinite(verts).all():
        bad = np.flatnonzero(~np.isfinite(verts).all(axis=1))
        raise MeshError(
            f"{name}: {len(bad)} vertices have NaN or infinite coordinates"
            f" (first: vertex {bad[0]}); repair or remove them"
        )
    if faces.size and (faces.min() < 0 or faces.max() >= len(verts)):
        raise MeshError(f"{name}: faces refer to vertex ids outside 0..{len(verts) - 1}")
    degenerate = (
        (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    )
    if degenerate.any():
        raise MeshError(
            f"{name}: {int(degenerate.sum())} faces repeat a vertex (first: face "
            f"{int(np.flatnonzero(degenerate)[0])}); remove degenerate faces"
        )


def half_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directed edges of every face corner.

    Args:
        faces: shape (F, 3).

    Returns:
        ``(tails, heads)``, each shape (3F,): half-edge ``3f + k`` runs from
        ``faces[f, k]`` to ``faces[f, (k + 1) % 3]``.
    """
    tails = faces.reshape(-1)
    heads = np.roll(faces, -1, axis=1).reshape(-1)
    return tails, heads


def boundary_half_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half-edges without a twin (the mesh boundary), in face orientation.

    Args:
        faces: shape (F, 3), assumed manifold and consistently oriented.

    Returns:
        ``(tails, heads)`` of the boundary half-edges, each shape (B,).
    """
    tails, heads = half_edges(faces)
    n = int(faces.max()) + 1
    forward = tails * n + heads
    backward = heads * n + tails
    has_twin = np.isin(forward, backward)
    return tails[~has_twin], heads[~has_twin]


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Boundary loops as vertex-id cycles in the faces' orientation.

    Args:
        faces: shape (F, 3), manifold and consistently oriented.

    Returns:
        One array of vertex ids per loop (each loop's vertex ``k`` is followed by ``k + 1``).
    """
    tails, heads = boundary_half_edges(faces)
    if len(tails) == 0:
        return []
    nxt = dict(zip(tails.tolist(), heads.tolist(), strict=True))
    loops = []
    remaining = set(nxt)
    while remaining:
        start = min(remaining)
        loop = [start]
        remaining.discard(start)
        v = nxt[start]
        while v != start:
            loop.append(v)
            remaining.discard(v)
            v = nxt[v]
        loops.append(np.asarray(loop, dtype=np.int64))
    return loops


def validate_mesh(verts: np.ndarray, faces: np.ndarray, kind: str, name: str = "mesh") -> None:
    """Check that a mesh can be flattened as a sphere (closed genus 0) or a disk.

    Checks, in order: array shapes, finite coordinates, face indices, degenerate faces, unused
    vertices, one connected component, edge-manifold, consistent orientation, vertex-manifold,
    and the topology: Euler characteristic 2 without boundary for ``"sphere"``, one boundary
    loop and Euler characteristic 1 for ``"disk"``.

    Args:
        verts: shape (V, 3).
        faces: shape (F, 3).
        kind: ``"sphere"`` or ``"disk"``.
        name: used in error messages (e.g. the file path).

    Raises:
        MeshError: naming the first failed check and how to fix it.
    """
    _check_arrays(verts, faces, name)
    n_verts = len(verts)
    used = np.zeros(n_verts, dtype=bool)
    used[faces.reshape(-1)] = True
    if not used.all():
        raise MeshError(
            f"{name}: {int((~used).sum())} vertices belong to no face (first: vertex "
            f"{int(np.flatnonzero(~used)[0])}); remove unreferenced vertices"
        )
    tails, heads = half_edges(faces)
    adjacency = sp.coo_matrix((np.ones(len(tails)), (tails, heads)), shape=(n_verts, n_verts))
    n_components, _ = connected_components(adjacency, directed=False)
    if n_components != 1:
        raise MeshError(
            f"{name}: has {n_components} connected components; keep only the main surface"
            " (one component) before making charts"
        )
    # Edge-manifold and orientation: each directed half-edge must occur once, and each
    # undirected edge at most twice.
    directed = tails * n_verts + heads
    _, directed_counts = np.unique(directed, return_counts=True)
    undirected = np.minimum(tails, heads) * n_verts + np.maximum(tails, heads)
    _, undirected_counts = np.unique(undirected, return_counts=True)
    if (undirected_counts > 2).any():
        raise MeshError(
            f"{name}: {int((undirected_counts > 2).sum())} edges are shared by more than two"
            " faces (non-manifold); repair the mesh (e.g. split non-manifold edges)"
        )
    if (directed_counts > 1).any():
        raise MeshError(
            f"{name}: faces are not consistently oriented ({int((directed_counts > 1).sum())}"
            " edges run the same way in both of their faces); fix the face winding"
        )
    n_edges = len(undirected_counts)
    b_tails = tails[~np.isin(directed, heads * n_verts + tails)]
    # Vertex-manifold: a vertex may start at most one boundary half-edge, and its faces must
    # form a single fan (checked through the Euler characteristic of its link below).
    if len(b_tails) and np.bincount(b_tails).max() > 1:
        raise MeshError(
            f"{name}: a vertex touches the boundary more than once (non-manifold vertex);"
            " repair the mesh"
        )
    _check_vertex_fans(faces, n_verts, name)
    euler = n_verts - n_edges + len(faces)
    loops = boundary_loops(faces) if len(b_tails) else []
    if kind == "sphere":
        if loops:
            raise MeshError(
                f"{name}: is open ({len(loops)} boundary loops, {len(b_tails)} boundary edges);"
                " sphere charts need a closed genus-0 surface: fill the holes, or use a disk"
                " chart (4 boundary landmarks) for a single-boundary patch"
            )
        if euler != 2:
            genus = (2 - euler) // 2
            raise MeshError(
                f"{name}: Euler characteristic is {euler} (genus {genus}); sphere charts need a"
                " closed genus-0 surface (characteristic 2): cut or fill its handles"
            )
    elif kind == "disk":
        if len(loops) != 1:
            raise MeshError(
                f"{name}: has {len(loops)} boundary loops; a disk chart needs exactly one"
                " (fill the other holes, e.g. mouth and eyes)"
            )
        if euler != 1:
            raise MeshError(
                f"{name}: Euler characteristic is {euler}; a disk has 1 (one boundary loop and"
                " no handles): cut or fill its handles"
            )
    else:
        raise ValueError(f"unknown chart kind {kind!r}; expected 'sphere' or 'disk'")


def _check_vertex_fans(faces: np.ndarray, n_verts: int, name: str) -> None:
    """Each vertex's faces must form one fan (else it is a non-manifold vertex).

    Corners of one vertex are joined across every interior edge at that vertex; a manifold
    mesh has exactly one group of joined corners per vertex.
    """
    tails, heads = half_edges(faces)
    key = tails * n_verts + heads
    twin_key = heads * n_verts + tails
    order = np.argsort(key)
    pos = np.searchsorted(key[order], twin_key)
    pos = np.minimum(pos, len(key) - 1)
    has_twin = key[order][pos] == twin_key
    h = np.flatnonzero(has_twin)
    twin = order[pos[has_twin]]
    # Half-edge h = 3f + k starts at corner h; its twin ends at v, at the twin's next corner.
    head_corner = (twin // 3) * 3 + (twin % 3 + 1) % 3
    n_corners = len(key)
    graph = sp.coo_matrix((np.ones(len(h)), (h, head_corner)), shape=(n_corners, n_corners))
    n_fans, labels = connected_components(graph, directed=False)
    if n_fans != n_verts:
        fans_per_vertex = np.bincount(
            tails[np.unique(labels, return_index=True)[1]], minlength=n_verts
        )
        v = int(np.argmax(fans_per_vertex))
        raise MeshError(
            f"{name}: vertex {v} joins {int(fans_per_vertex[v])} separate fans of faces"
            " (non-manifold vertex); split it into one vertex per fan"
        )


def validate_landmarks(
    landmarks: Sequence[int], n_verts: int, name: str = "mesh", boundary: np.ndarray | None = None
) -> np.ndarray:
    """Check landmark vertex ids: integers in range and pairwise distinct.

    Args:
        landmarks: vertex ids, length P.
        n_verts: number of mesh vertices V.
        name: used in error messages.
        boundary: if given, the ids of boundary vertices each landmark must be one of.

    Returns:
        The landmarks as an int64 array of shape (P,).
    """
    ids = np.asarray(landmarks)
    if ids.ndim != 1 or len(ids) == 0:
        raise MeshError(f"{name}: landmarks must be a non-empty list of vertex ids")
    if not np.issubdtype(ids.dtype, np.integer):
        raise MeshError(f"{name}: landmarks must be integer vertex ids, got {ids.dtype}")
    ids = ids.astype(np.int64)
    out = (ids < 0) | (ids >= n_verts)
    if out.any():
        raise MeshError(
            f"{name}: landmark vertex id {int(ids[out][0])} is out of range 0..{n_verts - 1};"
            " landmarks are 0-based vertex ids of this mesh"
        )
    values, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        raise MeshError(
            f"{name}: landmark vertex id {int(values[counts > 1][0])} is repeated; landmarks"
            " must be distinct vertices"
        )
    if boundary is not None:
        off = ~np.isin(ids, boundary)
        if off.any():
            raise MeshError(
                f"{name}: landmark vertex {int(ids[off][0])} is not on the boundary; disk charts"
                " need their 4 landmarks on the boundary loop"
            )
    return ids
