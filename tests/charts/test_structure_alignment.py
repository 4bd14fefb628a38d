"""Chart structure, rigidity, symmetry groups and the template operator cache."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.charts.multichart import build_chart_operators
from rank3dgan.charts.structure import ChartStructure, StructureError, parse_charts
from rank3dgan.charts.symmetry import orbit, reflect_disk, rotate_sphere, symmetrize


def test_structure_errors():
    with pytest.raises(StructureError, match="at least one"):
        ChartStructure((1, 2, 3), ())
    with pytest.raises(StructureError, match="landmark index 3"):
        ChartStructure((1, 2, 3), ((0, 1, 3),))
    with pytest.raises(StructureError, match="repeats"):
        ChartStructure((1, 2, 3), ((0, 1, 1),))
    with pytest.raises(StructureError, match="all be triplets"):
        ChartStructure((1, 2, 3, 4), ((0, 1, 2), (0, 1, 2, 3)))
    with pytest.raises(StructureError, match="3 .*or 4"):
        parse_charts(["0,1"])
    with pytest.raises(StructureError, match="comma-separated"):
        parse_charts(["a,b,c"])
    assert parse_charts(["0,1,2", "2, 3, 4"]) == ((0, 1, 2), (2, 3, 4))


def test_landmark_pixels_of_a_triplet():
    s = ChartStructure((10, 20, 30), ((0, 1, 2),))
    assert s.landmark_pixels(8).tolist() == [[0, 0, 4, 4], [1, 0, 0, 0], [2, 0, 4, 0], [2, 0, 0, 4]]
    assert ChartStructure.from_json(s.to_json()) == ChartStructure(
        s.landmarks, s.charts, s.landmark_names
    )


def test_rigidity_rank(sphere_mesh, sphere_structure):
    v, _ = sphere_mesh
    rank, full = sphere_structure.rigidity_rank(v)
    assert rank == full == 4 * 6 - 4
    # Two charts sharing one landmark: the second chart's scale is free.
    loose = ChartStructure(sphere_structure.landmarks, ((0, 2, 4), (4, 1, 3)))
    rank, full = loose.rigidity_rank(v)
    assert rank == full - 1
    # Two charts sharing two landmarks are rigid (2 x 3 equations for 4 unknowns).
    pair = ChartStructure(sphere_structure.landmarks, ((0, 2, 4), (0, 2, 5)))
    assert pair.rigidity_rank(v) == (4, 4)


@pytest.mark.parametrize("lib", ["numpy", "torch"])
def test_symmetry_groups(lib):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2, 3, 8, 8))
    x = torch.tensor(x) if lib == "torch" else x
    to_np = (lambda a: a.numpy()) if lib == "torch" else np.asarray
    np.testing.assert_array_equal(to_np(rotate_sphere(x, 4)), to_np(x))
    # R(i, j) = x[(-j) mod n, i]
    r = to_np(rotate_sphere(x))
    xn = to_np(x)
    for i, j in ((0, 0), (1, 2), (5, 7), (3, 0)):
        assert r[..., i, j].tolist() == xn[..., (-j) % 8, i].tolist()
    # Disk reflections are k -> (-k) mod n: they fix pixels 0 and n/2.
    d = to_np(reflect_disk(x, True, False))
    np.testing.assert_array_equal(d[..., 0, :], xn[..., 0, :])
    np.testing.assert_array_equal(d[..., 4, :], xn[..., 4, :])
    np.testing.assert_array_equal(d[..., 1, :], xn[..., 7, :])
    for kind in ("sphere", "disk"):
        for reduce in ("mean", "max"):
            p = symmetrize(x, kind, reduce)
            for image in orbit(p, kind):
                np.testing.assert_allclose(to_np(image), to_np(p), atol=1e-12)
            np.testing.assert_allclose(to_np(symmetrize(p, kind, reduce)), to_np(p), atol=1e-12)
    with pytest.raises(ValueError, match="unknown chart kind"):
        orbit(x, "torus")


def test_template_operators_are_built_once_per_template(sphere_mesh, sphere_structure):
    from rank3dgan.charts import multichart

    v, f = sphere_mesh
    first = multichart.template_operators(v, f, sphere_structure, 16)
    # The same template (another copy of it) comes back without flattening again.
    assert multichart.template_operators(v.copy(), f.copy(), sphere_structure, 16) is first
    fresh = build_chart_operators(v, f, sphere_structure, 16)
    assert (first.sampling != fresh.sampling).nnz == 0 and (first.lift != fresh.lift).nnz == 0
    # Another size or a moved vertex is another template.
    assert multichart.template_operators(v, f, sphere_structure, 8).size == 8
    moved = v.copy()
    moved[0] *= 1.01
    assert multichart.template_operators(moved, f, sphere_structure, 16) is not first
    for size in range(2, 2 + 2 * multichart.TEMPLATE_CACHE_SIZE, 2):  # the oldest is dropped
        multichart.template_operators(v, f, sphere_structure, 2 * size)
    assert multichart.template_operators(v, f, sphere_structure, 16) is not first
