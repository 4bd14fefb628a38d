"""Orbifold flattening: exact geometric properties of the type-I sphere and free-square disk."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from rank3dgan.geometry.cut import MeshTopology, shortest_path
from rank3dgan.geometry.flatten import MeshFlattener
from rank3dgan.geometry.laplacian import corner_cotangents, cotan_laplacian, edge_weights
from rank3dgan.geometry.mesh import MeshError

from testmeshes import bumpy_sphere, extreme_landmarks


def slow_laplacian(verts, faces, min_weight):
    """Edge by edge: w_ij = (cot alpha + cot beta) / 2 from the two opposite angles."""
    n = len(verts)
    weights = {}
    for face in faces:
        for k in range(3):
            o, i, j = face[k], face[(k + 1) % 3], face[(k + 2) % 3]
            u, v = verts[i] - verts[o], verts[j] - verts[o]
            cot = np.dot(u, v) / np.linalg.norm(np.cross(u, v))
            key = (min(i, j), max(i, j))
            weights[key] = weights.get(key, 0.0) + 0.5 * cot
    lap = np.zeros((n, n))
    for (i, j), w in weights.items():
        w = max(w, min_weight) if min_weight is not None else w
        lap[i, j] = lap[j, i] = -w
    lap[np.diag_indices(n)] = -lap.sum(axis=1)
    return lap


@pytest.mark.parametrize("min_weight", [None, 1e-2])
def test_laplacian_matches_edge_by_edge(min_weight):
    v, f = bumpy_sphere(1, jitter=0.05)
    fast = cotan_laplacian(v, f, min_weight).toarray()
    np.testing.assert_allclose(fast, slow_laplacian(v, f, min_weight), atol=1e-12)


def test_cotangents_of_right_triangle():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    cot = corner_cotangents(v, np.array([[0, 1, 2]]))
    np.testing.assert_allclose(cot, [[0.0, 1.0, 1.0]], atol=1e-15)


@pytest.fixture(scope="module")
def jittered():
    v, f = bumpy_sphere(3, stretch=2.5, jitter=0.01)
    lm = extreme_landmarks(v)
    return v, f, (lm[0], lm[2], lm[4])


@pytest.fixture(scope="module")
def flat(jittered):
    v, f, cones = jittered
    return MeshFlattener(f, len(v), "scipy").flatten_sphere(v, cones)


def corner_angles(corners):
    """Angle at every corner of the flat triangles, shape (F, 3)."""
    out = np.empty(corners.shape)
    for k in range(3):
        a = corners[:, (k + 1) % 3] - corners[:, k]
        b = corners[:, (k + 2) % 3] - corners[:, k]
        out[:, k] = np.abs(np.angle(b / a))
    return out


def test_sphere_area_is_four_and_no_flips(flat):
    areas = flat.signed_areas()
    assert areas.sum() == pytest.approx(4.0, abs=1e-10)
    assert (areas > 0).all()


def test_sphere_cones_are_fixed(flat):
    a, b, c = flat.cones
    z = flat.vertex_positions
    assert z[a] == -1 - 1j and z[b] == 1 + 1j and z[c] == 1 - 1j
    # c's B copy sits at -1+i.
    c_corners = flat.corners[flat.faces == c]
    assert set(np.round(c_corners, 12).tolist()) == {1 - 1j, -1 + 1j}


def test_sphere_angle_sums(flat):
    angles = corner_angles(flat.corners)
    total = np.bincount(flat.faces.reshape(-1), angles.reshape(-1))
    a, b, c = flat.cones
    np.testing.assert_allclose(total[[a, b, c]], [np.pi / 2, np.pi / 2, np.pi], atol=1e-9)
    others = np.setdiff1d(np.arange(len(total)), [a, b, c])
    np.testing.assert_allclose(total[others], 2 * np.pi, atol=1e-9)


def test_edges_agree_across_faces_up_to_seam_rotation(jittered, flat):
    """An uncut edge has the same flat vector in both faces; a cut edge a rotated one."""
    v, f, _ = jittered
    tails = f.reshape(-1)
    heads = np.roll(f, -1, 1).reshape(-1)
    corners = flat.corners.reshape(-1)
    head_corners = np.roll(flat.corners, -1, 1).reshape(-1)
    vector = {
        (int(t), int(h)): corners[i] - head_corners[i] for i, (t, h) in enumerate(zip(tails, heads))
    }
    path = flat.cut.tolist()
    cut_edges = {frozenset(e) for e in zip(path[:-1], path[1:])}
    ratios = []
    for (t, h), d in vector.items():
        if t > h:
            continue
        twin = -vector[(h, t)]
        if frozenset((t, h)) in cut_edges:
            ratios.append(d / twin)
        else:
            assert abs(d - twin) < 1e-9
    # Cut edges: the two sides differ by a quarter turn.
    np.testing.assert_allclose(np.abs(ratios), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.real(ratios)), 0.0, atol=1e-9)


def test_free_vertices_are_weighted_means_with_seam_rotations(jittered, flat):
    """The discrete harmonic condition sum_j w_ij (z_j - z_i) = 0 in i's own frame."""
    v, f, cones = jittered
    i_idx, j_idx, w = edge_weights(v, f)
    weight = dict(zip(zip(i_idx.tolist(), j_idx.tolist()), w))
    residual = np.zeros(len(v), dtype=complex)
    scale = np.zeros(len(v))
    for face, zc in zip(f, flat.corners):
        for k in range(3):
            p, q = int(face[k]), int(face[(k + 1) % 3])
            # Half-edge p -> q lives in exactly one face: each oriented edge counted once per end.
            wpq = weight[(min(p, q), max(p, q))]
            d = zc[(k + 1) % 3] - zc[k]
            residual[p] += wpq * d / _frame(flat, p, zc[k])
            scale[p] += wpq * abs(d)
    free = np.setdiff1d(np.arange(len(v)), cones)
    assert np.abs(residual[free] / scale[free]).max() < 1e-9


def _frame(flat, vertex, corner_position):
    """Rotation of the copy that holds this corner: 1 for the A copy, +-i for B copies."""
    z = flat.vertex_positions[vertex]
    a, b = -1 - 1j, 1 + 1j
    for omega, centre in ((1, 0), (1j, a), (-1j, b)):
        if abs(centre + omega * (z - centre) - corner_position) < 1e-9:
            return omega
    raise AssertionError("corner is not a seam image of its vertex")


def test_charts_do_not_depend_on_the_cut(jittered):
    from rank3dgan.geometry.operators import sampling_matrix

    v, f, cones = jittered
    flattener = MeshFlattener(f, len(v), "scipy")
    first = flattener.flatten_sphere(v, cones)
    # Another cut: shortest paths under random edge lengths.
    topo = MeshTopology(f, len(v))
    rng = np.random.default_rng(3)
    graph = topo.edge_graph(v)
    graph.data *= rng.uniform(0.2, 5.0, graph.nnz)
    graph = graph.maximum(graph.T)
    a, b, c = cones
    leg1 = shortest_path(graph, a, c)
    keep = np.ones(len(v), dtype=bool)
    keep[leg1[:-1]] = False
    masked = sp.diags(keep.astype(float)) @ graph @ sp.diags(keep.astype(float))
    leg2 = shortest_path(masked.tocsr(), c, b)
    other_path = np.concatenate([leg1, leg2[1:]])
    assert not np.array_equal(other_path, first.cut)
    second = flattener.flatten_sphere(v, cones, path=other_path)
    w1 = sampling_matrix(f, [first], 32, len(v))
    w2 = sampling_matrix(f, [second], 32, len(v))
    np.testing.assert_allclose(w1 @ v, w2 @ v, atol=1e-8)


def test_adjacent_cones_work():
    v, f = bumpy_sphere(2)
    a = 0
    neighbours = np.unique(f[(f == a).any(axis=1)])
    b, c = (int(x) for x in neighbours[neighbours != a][:2])
    flat = MeshFlattener(f, len(v), "scipy").flatten_sphere(v, (a, b, c))
    assert flat.signed_areas().sum() == pytest.approx(4.0)


def test_repeated_cone_refused(jittered):
    v, f, _ = jittered
    with pytest.raises(MeshError, match="distinct"):
        MeshFlattener(f, len(v), "scipy").flatten_sphere(v, (1, 1, 2))


def test_disk_flattening(disk_mesh):
    v, f, cones = disk_mesh
    flat = MeshFlattener(f, len(v), "scipy").flatten_disk(v, tuple(cones))
    z = flat.vertex_positions
    np.testing.assert_array_equal(z[cones], [-1 + 1j, 1 + 1j, 1 - 1j, -1 - 1j])
    areas = flat.signed_areas()
    assert abs(areas.sum()) == pytest.approx(4.0, abs=1e-9)
    assert (np.sign(areas) == np.sign(areas.sum())).all()
    # Boundary vertices lie on the square's sides.
    on_side = np.minimum(np.abs(np.abs(z.real) - 1), np.abs(np.abs(z.imag) - 1))
    assert on_side[flat.cut].max() < 1e-12
    # Either direction along the boundary is accepted; reversing mirrors the chart.
    reverse = MeshFlattener(f, len(v), "scipy").flatten_disk(v, tuple(cones[::-1]))
    assert reverse.signed_areas().sum() == pytest.approx(-areas.sum())


def test_disk_landmarks_out_of_order_refused(disk_mesh):
    v, f, cones = disk_mesh
    shuffled = (cones[0], cones[2], cones[1], cones[3])
    with pytest.raises(MeshError, match="boundary order"):
        MeshFlattener(f, len(v), "scipy").flatten_disk(v, shuffled)


def test_cholmod_matches_scipy_when_installed(jittered):
    from rank3dgan.geometry.sparse_solve import cholmod_available

    if not cholmod_available():
        pytest.skip("scikit-sparse (optional CHOLMOD accelerator) is not installed")
    v, f, cones = jittered
    ref = MeshFlattener(f, len(v), "scipy").flatten_sphere(v, cones)
    fast = MeshFlattener(f, len(v), "cholmod").flatten_sphere(v, cones)
    np.testing.assert_allclose(fast.corners, ref.corners, atol=1e-10)
