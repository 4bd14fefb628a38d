"""folder, pca-npz, bfm2009 and bfm2017 on small files written here."""

import sys

import numpy as np
import pytest
import trimesh

from rank3dgan.data import DatasetError, SourceError, get_source, prepare_dataset

from .conftest import tetra_sphere, write_pca_npz, write_structure


def _folder(tmp_path, n=8, suffixes=(".obj", ".ply")):
    verts, faces = tetra_sphere(1)
    d = tmp_path / "meshes"
    d.mkdir()
    size = np.linspace(1.0, 2.0, n)  # ground truth "size" grows with the index
    for k in range(n):
        m = trimesh.Trimesh(verts * size[k], faces, process=False)
        m.export(d / f"m{k}{suffixes[k % len(suffixes)]}")
    rows = ["more,less,attribute"]
    rows += [
        f"m{k + 1},m{k}.obj,size" if k % 2 == 0 else f"m{k + 1},m{k},size" for k in range(n - 1)
    ]
    rows += ["m0,m7,smallness", "m2,m5,smallness"]
    (d / "pairs.csv").write_text("\n".join(rows) + "\n")
    write_structure(d / "structure.json")
    return d


def test_folder_roundtrip(tmp_path):
    d = _folder(tmp_path)
    ds = prepare_dataset("folder", tmp_path / "ds", holdout=0.0, source_options={"path": str(d)})
    assert ds.attribute_names == ("size", "smallness")
    assert ds.verts.shape == (8, 42, 3)
    v0 = trimesh.load(d / "m3.ply", process=False).vertices
    np.testing.assert_allclose(ds.verts[3], v0, rtol=1e-6)  # vertex order kept
    p = ds.pairs
    assert len(p) == 9
    size = np.linalg.norm(ds.verts, axis=2).mean(axis=1)
    for i, j, lab in zip(p.i, p.j, p.labels, strict=True):
        if lab[0] >= 0:
            assert lab[0] == int(size[i] > size[j])
        if lab[1] >= 0:
            assert lab[1] == int(size[i] < size[j])
    assert np.isnan(ds.attributes).all()  # folder meshes come without ground truth


def test_folder_refuses_mismatched_vertex_count(tmp_path):
    d = _folder(tmp_path)
    verts, faces = tetra_sphere(2)
    trimesh.Trimesh(verts, faces, process=False).export(d / "m4.obj")
    with pytest.raises(DatasetError, match="m4.obj.*not in correspondence"):
        prepare_dataset("folder", tmp_path / "ds", source_options={"path": str(d)})
    assert not (tmp_path / "ds").exists()


def test_folder_refuses_bad_csv_and_attributes(tmp_path):
    d = _folder(tmp_path)
    with pytest.raises(SourceError, match="no attribute 'age'"):
        prepare_dataset(
            "folder", tmp_path / "ds", attributes=["age"], source_options={"path": str(d)}
        )
    (d / "pairs.csv").write_text("more,less,attribute\nm1,nobody,size\n")
    with pytest.raises(DatasetError, match="pairs.csv:2: unknown mesh 'nobody'"):
        get_source("folder", path=str(d)).sample(None, (), np.random.default_rng(0))
    (d / "pairs.csv").write_text("a,b\n")
    with pytest.raises(DatasetError, match="header"):
        get_source("folder", path=str(d)).sample(None, (), np.random.default_rng(0))
    (d / "pairs.csv").write_text("more,less,attribute\nm1,m2,size\nm2,m1,size\n")
    with pytest.raises(DatasetError, match="both ways"):
        get_source("folder", path=str(d)).sample(None, (), np.random.default_rng(0))


def test_folder_refuses_bad_structure(tmp_path):
    d = _folder(tmp_path)
    write_structure(d / "structure.json", {"a": 0, "b": 5, "c": 999}, [["a", "b", "c"]])
    with pytest.raises(DatasetError, match="outside the mesh"):
        get_source("folder", path=str(d)).template()
    write_structure(d / "structure.json", {"a": 0, "b": 5, "c": 9}, [["a", "b", "zz"]])
    with pytest.raises(DatasetError, match="unknown landmarks"):
        get_source("folder", path=str(d)).template()


def test_pca_npz_sampling_matches_the_model(tmp_path):
    path = write_pca_npz(tmp_path / "m.npz")
    src = get_source("pca-npz", path=str(path))
    s = src.sample(50, ("pc1",), np.random.default_rng(0))
    z = np.load(path)
    expect = z["mean"] + s.params @ (z["basis"] * z["std"][:, None, None]).reshape(4, -1)
    np.testing.assert_allclose(src.vertices(s.params).reshape(50, -1), expect, atol=1e-5)
    np.testing.assert_allclose(s.attributes[:, 0], s.params[:, 1])
    assert (np.abs(s.params[:, 1]) >= 2).all() and (np.abs(s.params) <= 3 + 1e-9).all()


@pytest.mark.parametrize(
    "override, match",
    [
        ({"std": None}, "missing arrays \\['std'\\]"),
        ({"std": np.ones(3)}, "'std' has shape"),
        ({"mean": np.full(126, np.nan)}, "'mean' holds NaN"),
        ({"faces": np.array([[0, 1, 500]])}, "'faces' must be"),
        ({"basis": np.zeros((4, 41, 3))}, "'basis' has shape"),
    ],
)
def test_pca_npz_refuses_malformed_files(tmp_path, override, match):
    path = write_pca_npz(tmp_path / "bad.npz", **override)
    with pytest.raises(DatasetError, match=match):
        get_source("pca-npz", path=str(path)).template()


def test_pca_npz_without_structure_needs_one(tmp_path):
    path = write_pca_npz(tmp_path / "m.npz", landmarks=None, triplets=None)
    with pytest.raises(SourceError, match="structure"):
        get_source("pca-npz", path=str(path)).template()
    s = write_structure(tmp_path / "s.json")
    t = get_source("pca-npz", path=str(path), structure=str(s)).template()
    assert t.structure.landmark_names == ("a", "b", "c", "d")


def _bfm_arrays(seed=0):
    verts, faces = tetra_sphere(1)
    rng = np.random.default_rng(seed)
    um = verts.reshape(-1, 1) * 1e5  # 10 cm sphere in micrometres
    pcs = rng.normal(size=(um.size, 5))
    ev = np.linspace(3e3, 1e3, 5)[:, None]
    return um, pcs, ev, faces


def test_bfm2009_mat(tmp_path):
    import scipy.io

    um, pcs, ev, faces = _bfm_arrays()
    scipy.io.savemat(tmp_path / "01_MorphableModel.mat",
                     {"shapeMU": um, "shapePC": pcs, "shapeEV": ev, "tl": faces + 1})  # fmt: skip
    s = write_structure(tmp_path / "s.json")
    opts = {"path": str(tmp_path / "01_MorphableModel.mat"), "structure": str(s)}
    ds = prepare_dataset("bfm2009", tmp_path / "ds", 40, 20, ("pc0",), source_options=opts)
    np.testing.assert_allclose(ds.template_verts, um.reshape(-1, 3) * 1e-6, rtol=1e-6)
    np.testing.assert_array_equal(ds.faces, faces)
    alpha = ds.params.astype(np.float64)
    expect = um + (pcs * ev.ravel()) @ alpha.T  # shapeEV holds standard deviations
    np.testing.assert_allclose(ds.verts.reshape(40, -1), (expect.T * 1e-6), atol=1e-6)
    scipy.io.savemat(tmp_path / "bad.mat", {"shapeMU": um})
    with pytest.raises(DatasetError, match="missing"):
        get_source("bfm2009", path=str(tmp_path / "bad.mat")).template()


def _write_bfm2017(path, with_expression=True):
    import h5py

    um, pcs, ev, faces = _bfm_arrays()
    with h5py.File(path, "w") as f:
        f["shape/model/mean"] = um.ravel() * 1e-3  # millimetres
        f["shape/model/pcaBasis"] = pcs
        f["shape/model/pcaVariance"] = ev.ravel() ** 2 * 1e-6
        f["shape/representer/cells"] = faces.T
        if with_expression:
            f["expression/model/mean"] = np.zeros(um.size)
            f["expression/model/pcaBasis"] = pcs[:, :2]
            f["expression/model/pcaVariance"] = np.ones(2)


def test_bfm2017_h5(tmp_path):
    pytest.importorskip("h5py")
    _write_bfm2017(tmp_path / "model2017-1_face12_nomouth.h5")
    s = write_structure(tmp_path / "s.json")
    src = get_source(
        "bfm2017", path=str(tmp_path / "model2017-1_face12_nomouth.h5"), structure=str(s)
    )
    assert src.attribute_names[-2:] == ("expression_pc0", "expression_pc1")
    ds = prepare_dataset("bfm2017", tmp_path / "ds", 30, 10, ("expression_pc1",),
                         source_options={"path": src.path, "structure": str(s)})  # fmt: skip
    assert ds.verts.shape == (30, 42, 3)
    np.testing.assert_allclose(ds.template_verts, _bfm_arrays()[0].reshape(-1, 3) * 1e-6, rtol=1e-6)


def test_bfm2017_without_h5py_fails_only_when_used(tmp_path, monkeypatch):
    (tmp_path / "x.h5").write_bytes(b"")
    monkeypatch.setitem(sys.modules, "h5py", None)
    get_source("bfm2009", path="unused.mat")  # other sources still construct
    with pytest.raises(SourceError, match="pip install"):
        get_source("bfm2017", path=str(tmp_path / "x.h5")).template()
