"""Small mesh operations the data sources need: boundary loops, hole filling, submeshes.

The geometry package owns the heavy machinery; these are the few topology helpers a source uses
to turn a morphable model's mesh into the closed (or disk) surface the charts need.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from rank3dgan.geometry.mesh import boundary_loops

__all__ = ["boundary_loops", "cut_and_fill", "fan_faces", "geodesic_distance", "Submesh"]


def fan_faces(loop: np.ndarray, center: int) -> np.ndarray:
    """Triangles closing one boundary loop with a fan around a new centre vertex.

    Args:
        loop: (L,) vertex ids in boundary half-edge order (as `boundary_loops` returns them).
        center: id of the new vertex.

    Returns:
        (L, 3) faces oriented consistently with the faces that own the loop.
    """
    a = loop
    b = np.roll(loop, -1)
    # The mesh owns half-edge a->b, so the fill must use b->a.
    return np.stack([b, a, np.full_like(a, center)], axis=1)


def euler_characteristic(faces: np.ndarray) -> int:
    """V - E + F of the mesh the faces span (V counts referenced vertices only)."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    n_edges = len(np.unique(edges, axis=0))
    return len(np.unique(faces)) - n_edges + len(faces)


def edge_graph(verts: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric sparse graph of mesh edges weighted by their 3-D length.

    Args:
        verts: (V, 3) positions.
        faces: (F, 3) vertex ids.

    Returns:
        (V, V) CSR matrix.
    """
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    w = np.linalg.norm(verts[e[:, 0]] - verts[e[:, 1]], axis=1)
    n = len(verts)
    g = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n))
    return (g + g.T).tocsr()


def geodesic_distance(verts: np.ndarray, faces: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Dijkstra distance along mesh edges from the nearest of `sources`.

    Args:
        verts: (V, 3) positions.
        faces: (F, 3) vertex ids.
        sources: (S,) vertex ids.

    Returns:
        (V,) distances (inf where unreachable).
    """
    d = dijkstra(edge_graph(verts, faces), indices=np.atleast_1d(sources), min_only=True)
    return np.asarray(d)


def n_components(faces: np.ndarray, n_verts: int) -> int:
    """Number of connected components among referenced vertices."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_verts, n_verts))
    _, lab = connected_components(g, directed=False)
    return len(np.unique(lab[np.unique(faces)]))


@dataclass(frozen=True)
class Submesh:
    """A mesh cut out of a source mesh, with holes closed by centroid vertices.

    Output vertex k < len(source_ids) is source vertex `source_ids[k]`; output vertex
    len(source_ids) + m is the mean of the source vertices `fill_loops[m]`. This map is fixed
    once per topology, so every shape of a morphable model gives a mesh in correspondence.
    """

    source_ids: np.ndarray
    """(V0,) int ids into the source mesh, increasing."""
    fill_loops: tuple[np.ndarray, ...]
    """Per fill vertex, the (L,) source ids of the loop it closes."""
    faces: np.ndarray
    """(F, 3) int faces of the output mesh."""

    @property
    def n_verts(self) -> int:
        """Number of output vertices V = V0 + number of fills."""
        return len(self.source_ids) + len(self.fill_loops)

    def apply(self, source_verts: np.ndarray) -> np.ndarray:
        """Map source vertex positions to the submesh.

        Args:
            source_verts: (..., Vs, 3) positions on the source mesh.

        Returns:
            (..., V, 3) positions on the submesh, same dtype.
        """
        parts = [source_verts[..., self.source_ids, :]]
        for loop in self.fill_loops:
            parts.append(source_verts[..., loop, :].mean(axis=-2, keepdims=True))
        return np.concatenate(parts, axis=-2)

    def to_output(self, source_ids: np.ndarray) -> np.ndarray:
        """Output ids of the given source vertex ids (−1 where not kept).

        Args:
            source_ids: (K,) int ids in the source mesh.

        Returns:
            (K,) int ids in the submesh.
        """
        pos = np.searchsorted(self.source_ids, source_ids)
        pos = np.clip(pos, 0, len(self.source_ids) - 1)
        return np.where(self.source_ids[pos] == source_ids, pos, -1)


def cut_and_fill(faces: np.ndarray, keep_faces: np.ndarray, fill: np.ndarray) -> Submesh:
    """Keep some faces of a mesh and close chosen boundary loops with centroid fans.

    Args:
        faces: (F, 3) faces of the source mesh.
        keep_faces: (F,) bool, the faces to keep.
        fill: (Lp,) bool per boundary loop of the kept faces (in `boundary_loops` order): close it.

    Returns:
        The submesh; fill vertices are appended in loop order.
    """
    kept = faces[keep_faces]
    loops = boundary_loops(kept)
    if len(fill) != len(loops):
        raise ValueError(f"fill has {len(fill)} flags for {len(loops)} boundary loops")
    source_ids = np.unique(kept)
    remap = np.full(faces.max() + 1, -1, dtype=np.int64)
    remap[source_ids] = np.arange(len(source_ids))
    out_faces = [remap[kept]]
    fill_loops = []
    for loop, do_fill in zip(loops, fill, strict=True):
        if do_fill:
            center = len(source_ids) + len(fill_loops)
            out_faces.append(fan_faces(remap[loop], center))
            fill_loops.append(loop)
    return Submesh(source_ids, tuple(fill_loops), np.concatenate(out_faces).astype(np.int64))
