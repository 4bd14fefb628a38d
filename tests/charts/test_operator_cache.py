"""Template operators are kept on disk: the second process reads what the first built, the
same operators to the bit, and a damaged or unwritable cache only costs a rebuild."""

from __future__ import annotations

import numpy as np
import pytest

from rank3dgan.charts import multichart, operator_cache

SIZE = 16


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RANK3DGAN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(multichart, "_TEMPLATE_OPERATORS", type(multichart._TEMPLATE_OPERATORS)())
    return tmp_path / "cache" / "operators"


def _forget_in_memory():
    multichart._TEMPLATE_OPERATORS.clear()


def _no_build(*args, **kwargs):
    raise AssertionError("the operators were rebuilt instead of read")


def _assert_same(a, b):
    for name in ("sampling", "lift", "lift_generated"):
        x, y = getattr(a, name).tocsr(), getattr(b, name).tocsr()
        assert x.shape == y.shape and x.dtype == y.dtype
        np.testing.assert_array_equal(x.indptr, y.indptr)
        np.testing.assert_array_equal(x.indices, y.indices)
        np.testing.assert_array_equal(x.data, y.data)
    np.testing.assert_array_equal(a.density, b.density)
    assert a.flips == b.flips and a.size == b.size and a.solver == b.solver
    assert a.structure is b.structure or a.structure.to_json() == b.structure.to_json()


def test_a_second_run_reads_the_operators_the_first_built(
    cache, monkeypatch, sphere_mesh, sphere_structure
):
    verts, faces = sphere_mesh
    built = multichart.template_operators(verts, faces, sphere_structure, SIZE)
    files = list(cache.glob("*.npz"))
    assert len(files) == 1 and not list(cache.glob(".*"))  # no temporary left behind
    _forget_in_memory()
    monkeypatch.setattr(multichart, "build_chart_operators", _no_build)
    read = multichart.template_operators(verts, faces, sphere_structure, SIZE)
    _assert_same(built, read)
    assert read.structure is sphere_structure
    np.testing.assert_array_equal(read.sample(verts), built.sample(verts))


def test_another_template_or_size_is_another_file(cache, sphere_mesh, sphere_structure):
    verts, faces = sphere_mesh
    multichart.template_operators(verts, faces, sphere_structure, SIZE)
    multichart.template_operators(verts, faces, sphere_structure, SIZE + 2)
    moved = verts.copy()
    moved[0] += 1e-3
    multichart.template_operators(moved, faces, sphere_structure, SIZE)
    assert len(list(cache.glob("*.npz"))) == 3


def test_the_key_changes_with_the_backend_and_the_code(monkeypatch, sphere_mesh, sphere_structure):
    verts, faces = (np.ascontiguousarray(a) for a in sphere_mesh)
    key = operator_cache.cache_key(verts, faces, sphere_structure, SIZE, "scipy")
    assert key != operator_cache.cache_key(verts, faces, sphere_structure, SIZE, "cholmod")
    monkeypatch.setattr(operator_cache, "code_digest", lambda: "edited geometry code")
    assert key != operator_cache.cache_key(verts, faces, sphere_structure, SIZE, "scipy")


def test_a_damaged_file_is_rebuilt_and_replaced(cache, sphere_mesh, sphere_structure):
    verts, faces = sphere_mesh
    built = multichart.template_operators(verts, faces, sphere_structure, SIZE)
    (path,) = cache.glob("*.npz")
    path.write_bytes(path.read_bytes()[:100])  # a torn file
    _forget_in_memory()
    again = multichart.template_operators(verts, faces, sphere_structure, SIZE)
    _assert_same(built, again)
    _forget_in_memory()
    assert operator_cache.read(path) is not None  # replaced by a whole one


def test_an_unwritable_cache_still_gives_the_operators(
    tmp_path, monkeypatch, capsys, sphere_mesh, sphere_structure
):
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")
    monkeypatch.setenv("RANK3DGAN_CACHE", str(blocked))
    monkeypatch.setattr(multichart, "_TEMPLATE_OPERATORS", type(multichart._TEMPLATE_OPERATORS)())
    verts, faces = sphere_mesh
    ops = multichart.template_operators(verts, faces, sphere_structure, SIZE)
    assert ops.sampling.shape == (len(sphere_structure.charts) * SIZE * SIZE, len(verts))
    assert "chart operators not cached" in capsys.readouterr().err
