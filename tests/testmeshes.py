"""Test meshes made by the tests themselves (nothing is downloaded)."""

from __future__ import annotations

import numpy as np
import trimesh


def bumpy_sphere(subdivisions: int = 3, stretch: float = 2.0, jitter: float = 0.0, seed: int = 0):
    """A closed genus-0 test mesh: an icosphere with bumps, stretched along x.

    Returns:
        ``(verts (V, 3), faces (F, 3))``.
    """
    mesh = trimesh.creation.icosphere(subdivisions)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    bump = 1.0 + 0.12 * np.sin(3 * v[:, [0]]) * np.cos(2 * v[:, [1]])
    v = v * bump * np.array([stretch, 1.0, 1.0])
    if jitter:
        rng = np.random.default_rng(seed)
        v = v + jitter * rng.standard_normal(v.shape)
    return v, np.asarray(mesh.faces, dtype=np.int64)


def uv_sphere(radius: float = 0.5, theta: int = 30, phi: int = 30):
    """A latitude-longitude sphere as VTK's ``vtkSphereSource`` (pyvista's ``Sphere()``) makes
    it at its defaults: two poles and ``phi - 2`` rings of ``theta`` points, fans at the poles
    and two triangles a quad between rings (842 vertices, 1,680 faces), outward.

    Returns:
        ``(verts (V, 3), faces (F, 3))``.
    """
    rings = phi - 2
    polar = np.arange(1, phi - 1) * np.pi / (phi - 1)  # (rings,)
    azimuth = np.arange(theta) * 2 * np.pi / theta  # (theta,)
    a, p = np.meshgrid(azimuth, polar, indexing="ij")  # (theta, rings)
    ring = np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], -1).reshape(-1, 3)
    verts = radius * np.concatenate([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], ring])

    def at(i, j):
        return 2 + (i % theta) * rings + j

    faces = []
    for i in range(theta):
        faces += [[0, at(i, 0), at(i + 1, 0)], [1, at(i + 1, rings - 1), at(i, rings - 1)]]
        for j in range(rings - 1):
            faces += [[at(i, j), at(i, j + 1), at(i + 1, j)]]
            faces += [[at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]]
    return verts, np.asarray(faces, dtype=np.int64)


def extreme_landmarks(verts: np.ndarray) -> list[int]:
    """Six landmarks at the +-x, +-y, +-z extremes."""
    ids = []
    for axis in range(3):
        ids += [int(np.argmax(verts[:, axis])), int(np.argmin(verts[:, axis]))]
    return ids


# Octahedral triplets over the 6 extreme landmarks (+x, -x, +y, -y, +z, -z): rigid and covering.
OCTA_TRIPLETS = ((0, 2, 4), (1, 3, 5), (0, 3, 4), (1, 2, 5), (2, 4, 1), (3, 5, 0))


def disk_patch(subdivisions: int = 4):
    """The upper half of a bumpy icosphere (a disk) and 4 boundary landmarks in loop order."""
    from rank3dgan.geometry.mesh import boundary_loops

    v, f = bumpy_sphere(subdivisions, stretch=1.3)
    keep = v[f].mean(axis=1)[:, 2] > 0.0
    sub = trimesh.Trimesh(v, f[keep], process=False)
    sub.remove_unreferenced_vertices()
    v, f = np.asarray(sub.vertices), np.asarray(sub.faces, dtype=np.int64)
    loop = boundary_loops(f)[0]
    n = len(loop)
    return v, f, [int(loop[0]), int(loop[n // 4]), int(loop[n // 2]), int(loop[3 * n // 4])]
