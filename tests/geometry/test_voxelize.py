"""The voxeliser against volumes and a slow winding-number reference; marching cubes closes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from rank3dgan.geometry.voxelize import cell_size, occupancy_mesh, voxelize

LO, HI = np.array([-0.5, -0.5, -0.5]), np.array([0.5, 0.5, 0.5])


def winding_inside(verts, faces, points):
    """Slow, obviously-correct inside test: the generalised winding number (solid angles)."""
    tri = verts[faces][None] - points[:, None, None, :]  # (P, F, 3, 3)
    a, b, c = tri[:, :, 0], tri[:, :, 1], tri[:, :, 2]
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc
    den += np.einsum("pfi,pfi->pf", b, c) * la + np.einsum("pfi,pfi->pf", c, a) * lb
    return np.abs(2 * np.arctan2(num, den).sum(axis=1) / (4 * np.pi)) > 0.5


def centres(res, lo=LO, hi=HI):
    h = cell_size(lo, hi, res)
    axes = [lo[k] + (np.arange(res) + 0.5) * h[k] for k in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def test_matches_the_winding_number_cell_for_cell():
    mesh = trimesh.creation.icosphere(2, radius=0.37)
    mesh.vertices += [0.03, -0.05, 0.02]  # off the grid's symmetry
    lo, hi = np.array([-0.5, -0.45, -0.5]), np.array([0.5, 0.5, 0.55])  # box cells
    occ = voxelize(mesh.vertices, mesh.faces, lo, hi, 12)
    slow = winding_inside(mesh.vertices, mesh.faces, centres(12, lo, hi)).reshape(12, 12, 12)
    assert occ.sum() > 100 and np.array_equal(occ, slow)


def test_sphere_volume_within_3_percent_at_32():
    mesh = trimesh.creation.icosphere(4, radius=0.4)
    occ = voxelize(mesh.vertices, mesh.faces, LO, HI, 32)
    volume = occ.sum() * np.prod(cell_size(LO, HI, 32))
    assert volume == pytest.approx(mesh.volume, rel=0.03)


@pytest.mark.parametrize("angle", [0.0, 0.6])
def test_box_volume_within_3_percent_at_32(angle):
    # Axis-aligned, the sides are whole cells (a face between two layers of centres would
    # count a whole layer in or out); turned, any sides.
    box = trimesh.creation.box([0.5, 0.375, 0.4375] if angle == 0 else [0.55, 0.35, 0.45])
    rot = trimesh.transformations.rotation_matrix(angle, [0.3, 0.2, 1.0])
    box.apply_transform(rot)
    occ = voxelize(box.vertices, box.faces, LO, HI, 32)
    volume = occ.sum() * np.prod(cell_size(LO, HI, 32))
    assert volume == pytest.approx(box.volume, rel=0.03)


def test_marching_cubes_is_watertight_and_outward():
    mesh = trimesh.creation.icosphere(3, radius=0.45)  # touches the box: the pad closes it
    occ = voxelize(mesh.vertices, mesh.faces, LO, HI, 32).astype(np.float32)
    verts, faces = occupancy_mesh(occ, LO, HI)
    out = trimesh.Trimesh(verts, faces, process=False)
    assert out.is_watertight and out.is_winding_consistent
    assert out.volume > 0 and out.volume == pytest.approx(mesh.volume, rel=0.05)
    assert np.abs(verts).max() <= 0.5 + 1e-6  # within the box: coordinates are metric


def test_an_empty_grid_gives_an_empty_mesh():
    verts, faces = occupancy_mesh(np.zeros((8, 8, 8)), LO, HI)
    assert verts.shape == (0, 3) and faces.shape == (0, 3)
