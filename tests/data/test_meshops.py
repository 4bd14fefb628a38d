import numpy as np
import trimesh

from rank3dgan.data.meshops import (
    boundary_loops,
    cut_and_fill,
    euler_characteristic,
    geodesic_distance,
    n_components,
)

from .conftest import tetra_sphere


def test_cut_and_fill_closes_holes_consistently():
    verts, faces = tetra_sphere(2)
    # Cut two separate caps: a sphere with two holes (chi = 0), then fill both.
    keep = np.abs(verts[faces][:, :, 2].mean(axis=1)) < 0.8
    loops = boundary_loops(faces[keep])
    assert len(loops) == 2
    assert euler_characteristic(faces[keep]) == 0
    sub = cut_and_fill(faces, keep, np.ones(2, bool))
    v = sub.apply(verts)
    mesh = trimesh.Trimesh(v, sub.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert euler_characteristic(sub.faces) == 2
    assert mesh.volume > 0  # fill orientation matches the outward faces
    assert n_components(sub.faces, sub.n_verts) == 1
    # fill vertices are the loop means; kept vertices map through to_output
    np.testing.assert_allclose(v[len(sub.source_ids)], verts[sub.fill_loops[0]].mean(axis=0))
    ids = sub.source_ids[[0, 5, 7]]
    np.testing.assert_array_equal(v[sub.to_output(ids)], verts[ids])
    assert (
        sub.to_output(np.array([int(np.setdiff1d(np.arange(len(verts)), sub.source_ids)[0])]))[0]
        == -1
    )


def test_boundary_loops_are_ordered_cycles():
    verts, faces = tetra_sphere(2)
    keep = verts[faces][:, :, 2].mean(axis=1) < 0.5
    (loop,) = boundary_loops(faces[keep])
    edges = {tuple(e) for f in faces[keep] for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    for a, b in zip(loop, np.roll(loop, -1), strict=True):
        assert (a, b) in edges and (b, a) not in edges


def test_geodesic_distance_matches_brute_force_on_a_path():
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    d = geodesic_distance(verts, faces, np.array([1]))
    np.testing.assert_allclose(d, [1, 0, 1, 2])  # 1 and 3 share no edge
