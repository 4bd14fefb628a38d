"""Cut paths and seam sides for sphere flattening (docs/charts.md).

The cut runs a -> c -> b through the three cones (c, the pi-cone, in the middle). The second
path avoids the first path's vertices so the cut is a simple path. The flattening never builds
the cut mesh: it only needs, for every face corner at a path vertex, which side of the seam
(A: left of a -> b, B: right) the face lies on.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from rank3dgan.geometry.mesh import MeshError


class MeshTopology:
    """Connectivity of a closed mesh, cached once per face array.

    Args:
        faces: shape (F, 3), manifold and consistently oriented.
        n_verts: number of vertices V.

    Attributes:
        edges: undirected edges ``(i, j)`` with ``i < j``, shape (E, 2).
        edge_half: for each edge, a half-edge ``3f + k`` running ``i -> j`` (or ``j -> i`` on a
            boundary), shape (E,); its tail corner is ``(f, k)``, head corner ``(f, k+1)``.
        half_face: dict ``tail * V + head -> face`` of every half-edge.
    """

    def __init__(self, faces: np.ndarray, n_verts: int) -> None:
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.n_verts = n_verts
        tails = self.faces.reshape(-1)
        heads = np.roll(self.faces, -1, axis=1).reshape(-1)
        key = tails * n_verts + heads
        self.half_face = dict(zip(key.tolist(), (np.arange(len(key)) // 3).tolist(), strict=True))
        lo, hi = np.minimum(tails, heads), np.maximum(tails, heads)
        undirected = lo * n_verts + hi
        # Prefer the half-edge running lo -> hi; fall back to hi -> lo (mesh boundary).
        order = np.lexsort((tails != lo, undirected))
        first = np.ones(len(order), dtype=bool)
        first[1:] = undirected[order[1:]] != undirected[order[:-1]]
        chosen = order[first]
        self.edges = np.stack([lo[chosen], hi[chosen]], axis=1)
        self.edge_half = chosen
        self.edge_key = undirected[chosen]  # sorted, for lookups

    def edge_graph(self, verts: np.ndarray, removed: np.ndarray | None = None) -> sp.csr_matrix:
        """Edge-length graph for shortest paths, optionally without some vertices.

        Args:
            verts: shape (V, 3).
            removed: vertex ids whose edges are dropped, shape (R,).

        Returns:
            Symmetric sparse (V, V) matrix of edge lengths.
        """
        i, j = self.edges[:, 0], self.edges[:, 1]
        length = np.linalg.norm(verts[i] - verts[j], axis=1)
        length = np.maximum(length, 1e-12)  # csgraph treats 0 as no edge
        if removed is not None and len(removed):
            mask = np.zeros(self.n_verts, dtype=bool)
            mask[removed] = True
            keep = ~(mask[i] | mask[j])
            i, j, length = i[keep], j[keep], length[keep]
        graph = sp.coo_matrix((length, (i, j)), shape=(self.n_verts, self.n_verts))
        return (graph + graph.T).tocsr()

    def face_of(self, tail: int, head: int) -> int:
        """The face holding the half-edge ``tail -> head``."""
        return self.half_face[tail * self.n_verts + head]


def shortest_path(graph: sp.csr_matrix, source: int, target: int) -> np.ndarray | None:
    """Vertex ids of a shortest path ``source .. target`` (both included), or None."""
    _, pred = dijkstra(graph, indices=source, return_predecessors=True, min_only=False)
    if source != target and pred[target] < 0:
        return None
    path = [target]
    while path[-1] != source:
        path.append(int(pred[path[-1]]))
    return np.asarray(path[::-1], dtype=np.int64)


def cut_path(
    topology: MeshTopology, verts: np.ndarray, cones: tuple[int, int, int], name: str = "mesh"
) -> np.ndarray:
    """A simple edge path a -> c -> b through the three cones.

    The first leg a -> c avoids b; the second leg c -> b avoids the first leg. When that fails
    (adjacent cones on thin features), the legs are found in the other order.

    Args:
        topology: the mesh connectivity.
        verts: shape (V, 3).
        cones: vertex ids ``(a, b, c)``; c is the pi-cone.
        name: used in error messages.

    Returns:
        Vertex ids along the cut from a through c to b, shape (m + 1,).

    Raises:
        MeshError: no simple path through the cones exists.
    """
    a, b, c = cones
    for first, second in (((a, c), (c, b)), ((c, b), (a, c))):
        other = b if first == (a, c) else a
        leg1 = shortest_path(topology.edge_graph(verts, np.array([other])), *first)
        if leg1 is None:
            continue
        # The leg shares its end vertex c with the other leg; every other vertex is removed.
        shared = c
        blocked = leg1[leg1 != shared]
        leg2 = shortest_path(topology.edge_graph(verts, blocked), *second)
        if leg2 is None:
            continue
        if first == (a, c):
            return np.concatenate([leg1, leg2[1:]])
        return np.concatenate([leg2, leg1[1:]])
    raise MeshError(
        f"{name}: no simple cut path through cones a={a}, c={c}, b={b}; pick landmarks that are"
        " not all crowded on one thin feature"
    )


def seam_sides(topology: MeshTopology, path: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Faces on the B side (right of a -> b) at every interior path vertex.

    Walking around path vertex ``v = p[k]`` from the face holding ``v -> p[k-1]`` to the face
    holding ``p[k+1] -> v`` visits exactly the faces on the right of the cut.

    Args:
        topology: the mesh connectivity.
        path: cut vertex ids a .. c .. b, shape (m + 1,).

    Returns:
        For each interior path index k (1..m-1), ``(k, faces_on_b_side)``.
    """
    faces = topology.faces
    sides = []
    for k in range(1, len(path) - 1):
        v, prev, nxt = int(path[k]), int(path[k - 1]), int(path[k + 1])
        f = topology.face_of(v, prev)
        fan = []
        for _ in range(len(faces)):
            fan.append(f)
            row = faces[f]
            corner = int(np.flatnonzero(row == v)[0])
            y = int(row[(corner + 2) % 3])  # face (v, x, y): next face holds v -> y
            if y == nxt:
                break
            f = topology.face_of(v, y)
        sides.append((k, np.asarray(fan, dtype=np.int64)))
    return sides
