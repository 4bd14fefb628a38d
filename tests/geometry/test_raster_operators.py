"""Rasteriser, sampling operator W and lift operator L."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.charts.multichart import build_chart_operators
from rank3dgan.charts.symmetry import reflect_disk, rotate_sphere
from rank3dgan.geometry.flatten import MeshFlattener
from rank3dgan.geometry.operators import apply_lift, apply_sampling, sampling_matrix
from rank3dgan.geometry.raster import HAVE_NUMBA, rasterize, rasterize_numpy
from rank3dgan.geometry.torch_ops import lift_charts, sample_charts, to_torch_sparse

from testmeshes import OCTA_TRIPLETS, bumpy_sphere, extreme_landmarks, uv_sphere


@pytest.fixture(scope="module")
def flat_and_mesh(sphere_mesh, sphere_structure):
    v, f = sphere_mesh
    flat = MeshFlattener(f, len(v), "scipy").flatten_sphere(v, sphere_structure.cones(0))
    return flat, v, f


def point_in_triangle_slow(corners, x, y):
    """Brute force: the most-inside triangle at one point (scalar loop)."""
    best, best_f, best_b = -np.inf, -1, None
    for f, tri in enumerate(corners):
        (x0, y0), (x1, y1), (x2, y2) = [(z.real, z.imag) for z in tri]
        det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        l1 = ((x - x0) * (y2 - y0) - (x2 - x0) * (y - y0)) / det
        l2 = ((x1 - x0) * (y - y0) - (x - x0) * (y1 - y0)) / det
        b = np.array([1 - l1 - l2, l1, l2])
        if b.min() > best:
            best, best_f, best_b = b.min(), f, b
    return best, best_f, best_b


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_numba_kernel_equals_numpy_reference(flat_and_mesh):
    flat, _, _ = flat_and_mesh
    for n in (16, 32):
        face_a, bary_a = rasterize(flat.corners, flat.kind, n)
        face_b, bary_b = rasterize_numpy(flat.corners, flat.kind, n)
        np.testing.assert_array_equal(face_a, face_b)
        np.testing.assert_array_equal(bary_a, bary_b)


def test_raster_agrees_with_brute_force(flat_and_mesh):
    from rank3dgan.geometry.raster import cover_copies

    flat, v, f = flat_and_mesh
    n = 8
    face, bary = rasterize_numpy(flat.corners, flat.kind, n)
    copies = cover_copies(flat.corners, flat.kind).reshape(-1, 3)
    rng = np.random.default_rng(0)
    for i, j in rng.integers(0, n, size=(12, 2)):
        x, y = -3 + 4 * j / n, -3 + 4 * i / n
        # The point may be covered by a copy shifted by a torus period.
        candidates = [
            point_in_triangle_slow(copies + dx + 1j * dy, x, y)
            for dx in (-4, 0, 4)
            for dy in (-4, 0, 4)
        ]
        score, tri, b = max(candidates, key=lambda c: c[0])
        assert score >= -1e-9
        value = (b[:, None] * v[f[tri % len(f)]]).sum(0)
        got = (bary[i, j][:, None] * v[f[face[i, j]]]).sum(0)
        np.testing.assert_allclose(got, value, atol=1e-9)


def test_full_coverage_and_exact_cone_pixels(sphere_mesh, sphere_structure):
    v, f = sphere_mesh
    n = 32
    ops = build_chart_operators(v, f, sphere_structure, n, "scipy")
    charts = ops.sample(v)
    assert np.isfinite(charts).all()
    rows = np.asarray(ops.sampling.sum(axis=1)).ravel()
    np.testing.assert_allclose(rows, 1.0, atol=1e-12)
    for landmark, k, r, c in sphere_structure.landmark_pixels(n):
        np.testing.assert_array_equal(charts[k, :, r, c], v[sphere_structure.landmarks[landmark]])


def test_sphere_charts_are_c4_invariant(sphere_mesh, sphere_structure):
    v, f = sphere_mesh
    charts = build_chart_operators(v, f, sphere_structure, 32, "scipy").sample(v)
    np.testing.assert_allclose(rotate_sphere(charts), charts, atol=1e-12)
    assert np.abs(np.flip(charts, -1) - charts).max() > 1e-2  # not a trivially flat chart


def test_disk_charts_are_reflection_invariant(disk_mesh):
    from rank3dgan.charts.structure import ChartStructure

    v, f, cones = disk_mesh
    structure = ChartStructure(cones, [(0, 1, 2, 3)])
    charts = build_chart_operators(v, f, structure, 32, "scipy").sample(v)
    for rows, cols in ((True, False), (False, True)):
        np.testing.assert_allclose(reflect_disk(charts, rows, cols), charts, atol=1e-12)
    # torch.flip (k -> n-1-k), the reference's mistake, is not a symmetry.
    assert np.abs(np.flip(charts, -1) - charts).max() > 1e-3


def test_w_equals_direct_barycentric_sampling(flat_and_mesh):
    flat, v, f = flat_and_mesh
    n = 16
    w = sampling_matrix(f, [flat], n, len(v))
    face, bary = rasterize(flat.corners, flat.kind, n)
    direct = (bary[..., None] * v[f[face]]).sum(axis=2)  # (n, n, 3)
    np.testing.assert_allclose(apply_sampling(w, v, n)[0], direct.transpose(2, 0, 1), atol=1e-12)
    # Batched sampling of meshes in correspondence equals one-by-one sampling.
    batch = np.stack([v, 2 * v, v + 1])
    out = apply_sampling(w, batch, n)
    for b in range(3):
        np.testing.assert_allclose(out[b], apply_sampling(w, batch[b], n), atol=1e-12)


def test_w_on_template_equals_per_mesh_sampling(sphere_mesh, sphere_structure):
    from rank3dgan.charts.multichart import mesh_charts

    v, f = sphere_mesh
    ops = build_chart_operators(v, f, sphere_structure, 16, "scipy")
    np.testing.assert_allclose(
        ops.sample(v), mesh_charts(v, f, sphere_structure, 16, "scipy"), atol=1e-6
    )


def test_lift_rows_sum_to_one_and_reproduce_affine_fields(sphere_mesh, sphere_structure):
    v, f = sphere_mesh
    ops = build_chart_operators(v, f, sphere_structure, 32, "scipy")
    for lift in (ops.lift, ops.lift_generated):
        np.testing.assert_allclose(np.asarray(lift.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    # Cone vertices come back exactly from the exact lift (they sit on pixels).
    rebuilt = ops.reconstruct(ops.sample(v))
    landmarks = list(sphere_structure.landmarks)
    np.testing.assert_allclose(rebuilt[landmarks], v[landmarks], atol=1e-12)


def test_roundtrip_error_shrinks_with_grid_size():
    from rank3dgan.charts.roundtrip import roundtrip
    from rank3dgan.charts.structure import ChartStructure

    from testmeshes import OCTA_TRIPLETS, extreme_landmarks

    v, f = bumpy_sphere(4)
    structure = ChartStructure(extreme_landmarks(v), OCTA_TRIPLETS)
    diag = np.linalg.norm(v.max(0) - v.min(0))
    errors = [roundtrip(v, f, structure, n, solver="scipy")["mean_mm"] / 1000 for n in (16, 32, 64)]
    assert errors[1] < 0.6 * errors[0] and errors[2] < 0.6 * errors[1]
    assert errors[2] < 2e-3 * diag  # the reference measured 1.8e-3 of the diagonal at 64^2


def test_torch_operators_match_scipy_and_pass_gradients(sphere_mesh, sphere_structure):
    v, f = sphere_mesh
    n = 16
    ops = build_chart_operators(v, f, sphere_structure, n, "scipy")
    w = to_torch_sparse(ops.sampling, dtype=torch.float64)
    lift = to_torch_sparse(ops.lift_generated, dtype=torch.float64)
    verts = torch.tensor(np.stack([v, 1.5 * v]), requires_grad=True)
    charts = sample_charts(w, verts, n)
    np.testing.assert_allclose(
        charts.detach().numpy(), apply_sampling(ops.sampling, verts.detach().numpy(), n)
    )
    back = lift_charts(lift, charts)
    np.testing.assert_allclose(
        back.detach().numpy(), apply_lift(ops.lift_generated, charts.detach().numpy())
    )
    back.sum().backward()
    assert verts.grad is not None and torch.isfinite(verts.grad).all()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_torch_operators_on_cuda(sphere_mesh, sphere_structure):
    v, f = sphere_mesh
    ops = build_chart_operators(v, f, sphere_structure, 16, "scipy")
    lift = to_torch_sparse(ops.lift, "cuda")
    charts = torch.tensor(ops.sample(v)[None], dtype=torch.float32, device="cuda")
    out = lift_charts(lift, charts).cpu().numpy()[0]
    np.testing.assert_allclose(out, apply_lift(ops.lift, ops.sample(v)), atol=1e-4)


def test_a_uv_sphere_round_trips_within_its_target():
    """pyvista's default sphere (842 vertices, thin triangles at the poles) at 64^2 through its
    six extremes (docs/targets.md: mean <= 2e-3 of the bounding-box diagonal, no flips)."""
    import trimesh

    from rank3dgan.charts.roundtrip import roundtrip
    from rank3dgan.charts.structure import ChartStructure

    v, f = uv_sphere()
    mesh = trimesh.Trimesh(v, f, process=False)
    assert (len(v), len(f)) == (842, 1680) and mesh.is_watertight and mesh.volume > 0
    report = roundtrip(v, f, ChartStructure(extreme_landmarks(v), OCTA_TRIPLETS), 64)
    diagonal = float(np.linalg.norm(v.max(0) - v.min(0)))
    assert report["mean_mm"] / 1000 / diagonal <= 2e-3
    assert report["flipped_triangles_all"] == 0 and report["coverage_ok"] and report["rigid"]
