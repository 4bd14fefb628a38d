"""Correspondence-free measures and the Chamfer nearest-real search."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from rank3dgan.evaluation.shapes import is_closed, mesh_volume_litres, shape_measures
from rank3dgan.evaluation.systems import _clouds, chamfer_nearest


def test_closedness_and_volumes():
    sphere = trimesh.creation.icosphere(3, radius=0.3)
    assert is_closed(sphere.faces)
    assert not is_closed(sphere.faces[1:])
    assert mesh_volume_litres(sphere.vertices, sphere.faces) == pytest.approx(
        1000 * sphere.volume, rel=1e-9
    )
    # The same surface as a soup of unconnected triangles: measured by occupancy.
    soup_v = sphere.vertices[sphere.faces].reshape(-1, 3)
    soup_f = np.arange(len(soup_v)).reshape(-1, 3)
    assert not is_closed(soup_f)
    assert mesh_volume_litres(soup_v, soup_f, cell=0.01) == pytest.approx(
        1000 * sphere.volume, rel=0.08
    )


def test_extents_follow_the_axes():
    box = trimesh.creation.box([0.3, 0.2, 1.7])
    m = shape_measures([(box.vertices, box.faces)])
    assert m["height"][0] == pytest.approx(1.7) and m["width"][0] == pytest.approx(0.3)
    assert m["depth"][0] == pytest.approx(0.2)
    assert m["volume"][0] == pytest.approx(1000 * 0.3 * 0.2 * 1.7)
    empty = shape_measures([(np.zeros((0, 3)), np.zeros((0, 3), int))])
    assert np.isnan(empty["height"][0])


def test_chamfer_nearest_finds_the_brute_force_answer():
    rng = np.random.default_rng(0)
    meshes = []
    for k in range(12):
        s = trimesh.creation.icosphere(2, radius=0.2 + 0.02 * k)
        s.vertices += rng.normal(scale=0.01, size=3)
        meshes.append((s.vertices, s.faces))
    refs = _clouds(meshes, 2000, 0)
    queries = _clouds(meshes[3:5], 2000, 100)  # other samples of references 3 and 4
    fast = chamfer_nearest(queries, refs, shortlist=3)
    brute = chamfer_nearest(queries, refs, shortlist=len(refs))
    np.testing.assert_allclose(fast, brute)
    # Each query's nearest is its own surface: a few mm (the sampling), far below the 20 mm
    # radius steps between the spheres.
    assert (fast < 5).all()
    assert chamfer_nearest([(np.zeros((0, 3)), np.zeros((0, 3)))], refs)[0] != 0


def test_arm_measures_are_nan_where_no_body_is_found():
    blob = trimesh.creation.icosphere(2, radius=0.01)  # a few 2 cm cells: nothing to search
    m = shape_measures([(blob.vertices, blob.faces)], arms=True)
    assert np.isfinite(m["volume"][0]) and np.isnan(m["arm_angle"][0])
