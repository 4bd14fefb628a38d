"""Every mesh validation error fires on a bad mesh, with a message naming the fix."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from rank3dgan.geometry.mesh import (
    MeshError,
    boundary_loops,
    load_mesh,
    validate_landmarks,
    validate_mesh,
)


@pytest.fixture()
def ico():
    m = trimesh.creation.icosphere(2)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def test_good_sphere_passes(ico):
    validate_mesh(*ico, "sphere")


def test_genus_one_torus_refused():
    m = trimesh.creation.torus(1.0, 0.3)
    with pytest.raises(MeshError, match="genus 1"):
        validate_mesh(np.asarray(m.vertices), np.asarray(m.faces), "sphere")


def test_two_components_refused(ico):
    v, f = ico
    v2 = np.concatenate([v, v + 5.0])
    f2 = np.concatenate([f, f + len(v)])
    with pytest.raises(MeshError, match="2 connected components"):
        validate_mesh(v2, f2, "sphere")


def test_nan_vertex_refused(ico):
    v, f = ico
    v = v.copy()
    v[7, 1] = np.nan
    with pytest.raises(MeshError, match="NaN.*vertex 7"):
        validate_mesh(v, f, "sphere")


def test_open_mesh_refused_for_sphere(ico):
    v, f = ico
    with pytest.raises(MeshError, match="open"):
        validate_mesh(v, f[1:], "sphere")


def test_inconsistent_orientation_refused(ico):
    v, f = ico
    f = f.copy()
    f[0] = f[0, ::-1]
    with pytest.raises(MeshError, match="consistently oriented"):
        validate_mesh(v, f, "sphere")


def test_non_manifold_edge_refused(ico):
    v, f = ico
    a, b = f[0, 0], f[0, 1]
    extra = np.array([[b, a, len(v)]])
    v2 = np.concatenate([v, [[3.0, 3.0, 3.0]]])
    with pytest.raises(MeshError, match="more than two faces"):
        validate_mesh(v2, np.concatenate([f, extra]), "sphere")


def test_non_manifold_vertex_refused(ico):
    v, f = ico
    # Two spheres glued at one vertex: one component, but vertex 0 joins two fans.
    v2 = np.concatenate([v, v[1:] + 3.0])
    remap = np.concatenate([[0], np.arange(1, len(v)) + len(v) - 1])
    f2 = np.concatenate([f, remap[f]])
    with pytest.raises(MeshError, match="non-manifold vertex"):
        validate_mesh(v2, f2, "sphere")


def test_quads_refused(ico):
    v, _ = ico
    with pytest.raises(MeshError, match="triangles"):
        validate_mesh(v, np.zeros((4, 4), dtype=np.int64), "sphere")


def test_degenerate_face_refused(ico):
    v, f = ico
    f = f.copy()
    f[3, 2] = f[3, 1]
    with pytest.raises(MeshError, match="repeat a vertex"):
        validate_mesh(v, f, "sphere")


def test_disk_checks(disk_mesh, ico):
    v, f, _ = disk_mesh
    validate_mesh(v, f, "disk")
    with pytest.raises(MeshError, match="0 boundary loops"):
        validate_mesh(*ico, "disk")


def test_landmark_checks(ico):
    v, _ = ico
    assert validate_landmarks([0, 5, 9], len(v)).tolist() == [0, 5, 9]
    with pytest.raises(MeshError, match="out of range"):
        validate_landmarks([0, len(v)], len(v))
    with pytest.raises(MeshError, match="repeated"):
        validate_landmarks([3, 4, 3], len(v))
    with pytest.raises(MeshError, match="not on the boundary"):
        validate_landmarks([0, 1], len(v), boundary=np.array([1, 2]))


def test_boundary_loop_follows_face_orientation(disk_mesh):
    v, f, _ = disk_mesh
    (loop,) = boundary_loops(f)
    # Each consecutive loop pair is a half-edge of some face, in the face's direction.
    halfs = {(int(a), int(b)) for a, b in zip(f.reshape(-1), np.roll(f, -1, 1).reshape(-1))}
    assert all((int(a), int(b)) in halfs for a, b in zip(loop, np.roll(loop, -1)))


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off"])
def test_load_keeps_vertex_order(tmp_path, ico, suffix):
    v, f = ico
    path = tmp_path / f"m{suffix}"
    trimesh.Trimesh(v, f, process=False).export(path)
    mesh = load_mesh(path)
    np.testing.assert_allclose(mesh.verts, v, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, f)


def test_load_errors(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        load_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "m.stl2"
    bad.write_text("x")
    with pytest.raises(MeshError, match="unsupported mesh format"):
        load_mesh(bad)
    empty = tmp_path / "e.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(MeshError):
        load_mesh(empty)
