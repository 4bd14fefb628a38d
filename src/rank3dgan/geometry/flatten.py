"""Orbifold Tutte embeddings: sphere type I (4,4,2) and the free-square disk (docs/charts.md).

Sphere: minimise the cotangent Dirichlet energy of the mesh cut along a -> c -> b with
``z_a = -1-i``, ``z_b = 1+i`` and seam copies related by rotations
(``z_B - z_a = +i (z_A - z_a)`` on the a..c half, ``z_B - z_b = -i (z_A - z_b)`` on c..b).
Eliminating the constraints leaves one unknown per vertex (its A copy) and a Hermitian
positive-definite system with the sparsity of the *uncut* Laplacian: each face corner's flat
position is ``omega * z_v + kappa`` with ``omega`` in {1, i, -i} (0 for fixed vertices).

Disk: 4 boundary cones to the square's corners, the boundary between two cones sliding on that
side's line; u and v decouple into two real SPD solves on the same pattern.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rank3dgan.geometry.cut import MeshTopology, cut_path, seam_sides
from rank3dgan.geometry.kinds import DISK, SPHERE
from rank3dgan.geometry.laplacian import DEFAULT_MIN_WEIGHT, edge_weights
from rank3dgan.geometry.mesh import MeshError, boundary_loops
from rank3dgan.geometry.sparse_solve import PatternSolver

SPHERE_A = -1 - 1j
SPHERE_B = 1 + 1j
SPHERE_C_A = 1 - 1j
SPHERE_C_B = -1 + 1j
DISK_CORNERS = np.array([-1 + 1j, 1 + 1j, 1 - 1j, -1 - 1j])


@dataclass(frozen=True)
class Flattening:
    """One chart's flat embedding of a mesh.

    Attributes:
        kind: ``"sphere"`` or ``"disk"``.
        cones: the cone vertex ids: ``(a, b, c)`` for spheres, 4 corners for disks.
        corners: flat position of every face corner (cut mesh), shape (F, 3), complex128.
        vertex_positions: one flat position per vertex (its A copy), shape (V,), complex128.
        cut: cut path vertex ids a .. c .. b (sphere) or the boundary loop (disk).
        faces: the mesh's faces, shape (F, 3), int64.
    """

    kind: str
    cones: tuple[int, ...]
    corners: np.ndarray
    vertex_positions: np.ndarray
    cut: np.ndarray
    faces: np.ndarray

    def signed_areas(self) -> np.ndarray:
        """Signed flat area of every face, shape (F,)."""
        z0, z1, z2 = self.corners.T
        return 0.5 * ((z1 - z0).conjugate() * (z2 - z0)).imag


class MeshFlattener:
    """Flattens meshes of one connectivity, caching topology, pattern and solver analysis.

    Args:
        faces: shape (F, 3), manifold and consistently oriented.
        n_verts: number of vertices V.
        solver: sparse backend (see :class:`PatternSolver`).
        min_weight: cotangent weight clamp (``None``: raw weights).
    """

    def __init__(
        self,
        faces: np.ndarray,
        n_verts: int,
        solver: str = "auto",
        min_weight: float | None = DEFAULT_MIN_WEIGHT,
    ) -> None:
        self.topology = MeshTopology(faces, n_verts)
        self.faces = self.topology.faces
        self.n_verts = n_verts
        self.min_weight = min_weight
        self._solver = PatternSolver(solver)
        self._build_pattern()
        self._weights_for: int | None = None
        self._weights: np.ndarray | None = None

    @property
    def backend(self) -> str:
        return self._solver.backend

    def _build_pattern(self) -> None:
        """CSC pattern of diag + both edge directions, and where each entry's value goes."""
        n = self.n_verts
        i, j = self.topology.edges.T
        rows = np.concatenate([np.arange(n), i, j])
        cols = np.concatenate([np.arange(n), j, i])
        slot = np.arange(len(rows))
        # A CSC matrix whose data are slot numbers tells where each (row, col) entry lives.
        probe = sp.csc_matrix((slot.astype(np.float64) + 1, (rows, cols)), shape=(n, n))
        probe.sort_indices()
        position = np.empty(len(rows), dtype=np.int64)
        position[probe.data.astype(np.int64) - 1] = np.arange(len(rows))
        self._indptr, self._indices = probe.indptr, probe.indices
        self._pos_diag = position[:n]
        self._pos_ij = position[n : n + len(i)]
        self._pos_ji = position[n + len(i) :]

    def _matrix(self, diag: np.ndarray, ij: np.ndarray, ji: np.ndarray) -> sp.csc_matrix:
        data = np.zeros(len(self._indices), dtype=np.result_type(diag, ij))
        data[self._pos_diag] = diag
        data[self._pos_ij] = ij
        data[self._pos_ji] = ji
        n = self.n_verts
        return sp.csc_matrix((data, self._indices, self._indptr), shape=(n, n))

    def weights(self, verts: np.ndarray) -> np.ndarray:
        """Clamped cot weights of ``topology.edges`` for these vertices, shape (E,) (cached)."""
        key = id(verts)
        if self._weights_for != key or self._weights is None:
            i, j, w = edge_weights(verts, self.faces, self.min_weight)
            if not np.array_equal(np.stack([i, j], 1), self.topology.edges):
                raise AssertionError("edge order mismatch")  # both sort by i * V + j
            self._weights, self._weights_for = w, key
        return self._weights

    def flatten_sphere(
        self,
        verts: np.ndarray,
        cones: tuple[int, int, int],
        name: str = "mesh",
        path: np.ndarray | None = None,
    ) -> Flattening:
        """Type-I (4,4,2) orbifold Tutte embedding for one landmark triplet.

        Args:
            verts: shape (V, 3), closed genus-0 mesh with this flattener's faces.
            cones: ``(a, b, c)``: two pi/2 cones and the pi cone c (middle of the cut).
            name: used in error messages.
            path: a simple edge path a .. c .. b to cut along (default: shortest paths). The
                embedding does not depend on it (up to round-off).

        Returns:
            The flattening; its cut-mesh area is 4 and its cones sit at -1-i, 1+i and
            1-i / -1+i (the two copies of c).
        """
        a, b, c = (int(v) for v in cones)
        if len({a, b, c}) != 3:
            raise MeshError(f"{name}: a triplet needs three distinct cone vertices, got {cones}")
        if path is None:
            path = cut_path(self.topology, verts, (a, b, c), name)
        path = np.asarray(path, dtype=np.int64)
        if path[0] != a or path[-1] != b or (path == c).sum() != 1:
            raise MeshError(f"{name}: a cut path must run a={a} .. c={c} .. b={b}")
        k_c = int(np.flatnonzero(path == c)[0])
        omega = np.ones(self.faces.shape, dtype=np.complex128)
        kappa = np.zeros(self.faces.shape, dtype=np.complex128)
        for k, fan in seam_sides(self.topology, path):
            v = path[k]
            corner = self.faces[fan] == v  # (len(fan), 3)
            rows, cols = np.nonzero(corner)
            f = fan[rows]
            if k < k_c:  # a..c half: z_B = a + i (z_A - a)
                omega[f, cols], kappa[f, cols] = 1j, (1 - 1j) * SPHERE_A
            elif k > k_c:  # c..b half: z_B = b - i (z_A - b)
                omega[f, cols], kappa[f, cols] = -1j, (1 + 1j) * SPHERE_B
            else:  # the pi cone's B copy
                omega[f, cols], kappa[f, cols] = 0, SPHERE_C_B
        for v, z in ((a, SPHERE_A), (b, SPHERE_B), (c, SPHERE_C_A)):
            at = self.faces == v
            fixed_b = at & (omega == 0)  # c's B copy stays
            omega[at & ~fixed_b] = 0
            kappa[at & ~fixed_b] = z
        z = self._solve_corners(verts, omega, kappa, fixed=np.array([a, b, c]))
        corners = omega * z[self.faces] + kappa
        positions = z.copy()
        positions[[a, b, c]] = [SPHERE_A, SPHERE_B, SPHERE_C_A]
        return Flattening(SPHERE, (a, b, c), corners, positions, path, self.faces)

    def _solve_corners(
        self, verts: np.ndarray, omega: np.ndarray, kappa: np.ndarray, fixed: np.ndarray
    ) -> np.ndarray:
        """Minimise sum_e w_e |omega_i z_i + kappa_i - omega_j z_j - kappa_j|^2 over free z.

        Args:
            verts: shape (V, 3).
            omega: corner rotation, shape (F, 3); 0 at fixed vertices.
            kappa: corner offset, shape (F, 3).
            fixed: ids of fixed vertices, shape (R,).

        Returns:
            z, shape (V,) complex128 (0 at fixed vertices).
        """
        w = self.weights(verts)
        half = self.topology.edge_half
        tail_corner = half
        head_corner = (half // 3) * 3 + (half % 3 + 1) % 3
        om, ka = omega.reshape(-1), kappa.reshape(-1)
        oi, oj = om[tail_corner], om[head_corner]
        di = ka[tail_corner] - ka[head_corner]
        i, j = self.faces.reshape(-1)[tail_corner], self.faces.reshape(-1)[head_corner]
        n = self.n_verts
        diag = np.bincount(i, w * np.abs(oi) ** 2, n) + np.bincount(j, w * np.abs(oj) ** 2, n)
        diag = diag.astype(np.complex128)
        diag[fixed] = 1.0
        kij = -w * oi.conjugate() * oj
        # Entries (i, j) and (j, i) of the pattern are stored for edges (lo, hi); the chosen
        # half-edge may run hi -> lo, so swap where needed.
        lo_first = i < j
        ij = np.where(lo_first, kij, kij.conjugate())
        ji = ij.conjugate()
        rhs = np.zeros(n, dtype=np.complex128)
        np.add.at(rhs, i, -w * oi.conjugate() * di)
        np.add.at(rhs, j, w * oj.conjugate() * di)
        rhs[fixed] = 0
        matrix = self._matrix(diag, ij, ji)
        return self._solver.solve(matrix, rhs)

    def flatten_disk(
        self, verts: np.ndarray, cones: tuple[int, int, int, int], name: str = "mesh"
    ) -> Flattening:
        """Free-square disk embedding: 4 boundary cones to the square's corners.

        Cone ``k`` goes to ``DISK_CORNERS[k]``: (-1, 1), (1, 1), (1, -1), (-1, -1). Boundary
        vertices between consecutive cones slide on the side joining their corners.

        Args:
            verts: shape (V, 3), a disk with this flattener's faces.
            cones: 4 boundary vertex ids in boundary order (either direction).
            name: used in error messages.

        Returns:
            The flattening (no cut: corners are the vertex positions).
        """
        loops = boundary_loops(self.faces)
        if len(loops) != 1:
            raise MeshError(f"{name}: a disk chart needs exactly one boundary loop")
        loop = loops[0]
        where = {int(v): k for k, v in enumerate(loop)}
        missing = [int(v) for v in cones if int(v) not in where]
        if missing:
            raise MeshError(
                f"{name}: disk landmark vertex {missing[0]} is not on the boundary loop"
                f" ({len(loop)} vertices); pick 4 boundary vertices"
            )
        pos = np.array([where[int(v)] for v in cones])
        if len(set(pos.tolist())) != 4:
            raise MeshError(f"{name}: the 4 disk landmarks must be distinct, got {cones}")
        shift = (pos - pos[0]) % len(loop)
        if np.all(np.diff(shift) > 0):
            ordered = loop
        elif np.all(np.diff((pos[0] - pos) % len(loop)) > 0):
            ordered = loop[::-1]
        else:
            raise MeshError(
                f"{name}: disk landmarks {tuple(int(v) for v in cones)} are not in boundary order;"
                " list them as they occur along the boundary loop"
            )
        start = int(np.flatnonzero(ordered == cones[0])[0])
        ordered = np.roll(ordered, -start)
        corner_at = [int(np.flatnonzero(ordered == v)[0]) for v in cones] + [len(ordered)]
        # Side s runs from corner s to corner s+1: top (y=1), right (x=1), bottom, left.
        fixed_u, fixed_v = {}, {}
        for s in range(4):
            za, zb = DISK_CORNERS[s], DISK_CORNERS[(s + 1) % 4]
            for v in ordered[corner_at[s] + 1 : corner_at[s + 1]]:
                if za.real == zb.real:  # vertical side: x fixed
                    fixed_u[int(v)] = za.real
                else:
                    fixed_v[int(v)] = za.imag
        for s, v in enumerate(cones):
            fixed_u[int(v)] = DISK_CORNERS[s].real
            fixed_v[int(v)] = DISK_CORNERS[s].imag
        u = self._solve_scalar(verts, fixed_u)
        v = self._solve_scalar(verts, fixed_v)
        z = u + 1j * v
        return Flattening(DISK, tuple(int(v) for v in cones), z[self.faces], z, ordered, self.faces)

    def _solve_scalar(self, verts: np.ndarray, fixed: dict[int, float]) -> np.ndarray:
        """Harmonic (clamped-cot) function with the given fixed values, shape (V,)."""
        n = self.n_verts
        w = self.weights(verts)
        i, j = self.topology.edges.T
        ids = np.fromiter(fixed.keys(), dtype=np.int64)
        values = np.zeros(n)
        values[ids] = np.fromiter(fixed.values(), dtype=np.float64)
        is_fixed = np.zeros(n, dtype=bool)
        is_fixed[ids] = True
        diag = np.bincount(i, w, n) + np.bincount(j, w, n)
        diag[is_fixed] = 1.0
        coupled = ~(is_fixed[i] | is_fixed[j])
        off = np.where(coupled, -w, 0.0)
        rhs = np.zeros(n)
        # Free row i, fixed column j: move -w * value_j to the right-hand side (and vice versa).
        np.add.at(rhs, i, np.where(~is_fixed[i] & is_fixed[j], w * values[j], 0.0))
        np.add.at(rhs, j, np.where(~is_fixed[j] & is_fixed[i], w * values[i], 0.0))
        rhs[is_fixed] = values[is_fixed]
        x = self._solver.solve(self._matrix(diag, off, off), rhs)
        return np.real(x)


def flatten_sphere(
    verts: np.ndarray, faces: np.ndarray, cones: tuple[int, int, int], solver: str = "auto"
) -> Flattening:
    """One-shot sphere flattening (see :meth:`MeshFlattener.flatten_sphere`)."""
    return MeshFlattener(faces, len(verts), solver).flatten_sphere(verts, cones)


def flatten_disk(
    verts: np.ndarray, faces: np.ndarray, cones: tuple[int, int, int, int], solver: str = "auto"
) -> Flattening:
    """One-shot disk flattening (see :meth:`MeshFlattener.flatten_disk`)."""
    return MeshFlattener(faces, len(verts), solver).flatten_disk(verts, cones)
