"""The dataset directory: contents, atomic write, refusal of corrupted directories."""

import json
import shutil

import numpy as np
import pytest

from rank3dgan.data import DatasetError, load_dataset, prepare_dataset
from rank3dgan.data.dataset import FILES

from .conftest import write_pca_npz


@pytest.fixture(scope="module")
def pca_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("pca")
    model = write_pca_npz(root / "model.npz")
    return prepare_dataset(
        "pca-npz", root / "ds", n_meshes=200, n_pairs=150, attributes=("pc0", "pc2"),
        holdout=0.2, label_noise=0.1, seed=5, source_options={"path": str(model)},
    )  # fmt: skip


def _copy(ds, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(ds.path, dst)
    return dst


def test_contents(pca_dataset):
    ds = pca_dataset
    assert set(FILES) | {"dataset.json"} == {p.name for p in ds.path.iterdir()}
    assert ds.verts.shape == (200, 42, 3) and ds.verts.dtype == np.float32
    assert isinstance(ds.verts, np.memmap)
    assert ds.attribute_names == ("pc0", "pc2")
    assert ds.attributes.shape == (200, 2)
    assert ds.meta["counts"]["pairs"] == 150 and len(ds.pairs) == 150
    assert ds.pairs.labels.dtype == np.int8
    assert ds.meta["seed"] == 5 and ds.meta["content_hash"]
    assert ds.structure.kind == "sphere" and len(ds.structure.triplets) == 2
    # ranked attributes sit in U(-3σ,-2σ) ∪ U(2σ,3σ), in σ units
    assert ((np.abs(ds.attributes) >= 2 - 1e-5) & (np.abs(ds.attributes) <= 3 + 1e-5)).all()
    # every clean label agrees with the ground truth; flipped ones disagree
    p = ds.pairs
    truth = ds.attributes[p.i] > ds.attributes[p.j]
    cmp = p.labels >= 0
    np.testing.assert_array_equal((p.labels == 1)[cmp], (truth ^ p.flipped)[cmp])


def test_same_seed_same_content(pca_dataset, tmp_path):
    opts = {"path": pca_dataset.meta["sampling"]["file"]}
    ds2 = prepare_dataset(
        "pca-npz", tmp_path / "again", n_meshes=200, n_pairs=150, attributes=("pc0", "pc2"),
        holdout=0.2, label_noise=0.1, seed=5, source_options=opts,
    )  # fmt: skip
    assert ds2.meta["files"] == pca_dataset.meta["files"]
    assert ds2.meta["content_hash"] == pca_dataset.meta["content_hash"]
    ds3 = prepare_dataset(
        "pca-npz", tmp_path / "other", n_meshes=200, n_pairs=150, attributes=("pc0", "pc2"),
        seed=6, source_options={"path": pca_dataset.meta["sampling"]["file"]},
    )  # fmt: skip
    assert ds3.meta["content_hash"] != pca_dataset.meta["content_hash"]


def test_refuses_existing_dir_without_overwrite(pca_dataset, tmp_path):
    src = {"path": pca_dataset.meta["sampling"]["file"]}
    out = tmp_path / "x"
    prepare_dataset("pca-npz", out, 20, 10, ("pc0",), source_options=src)
    with pytest.raises(DatasetError, match="overwrite"):
        prepare_dataset("pca-npz", out, 20, 10, ("pc0",), source_options=src)
    ds = prepare_dataset("pca-npz", out, 30, 10, ("pc0",), source_options=src, overwrite=True)
    assert len(ds) == 30
    assert [p.name for p in tmp_path.iterdir()] == ["x"]  # no temp or old dirs left


def test_interrupted_write_leaves_nothing(pca_dataset, tmp_path):
    def boom(done, total):
        raise KeyboardInterrupt

    src = {"path": pca_dataset.meta["sampling"]["file"]}
    with pytest.raises(KeyboardInterrupt):
        prepare_dataset(
            "pca-npz", tmp_path / "y", 20, 10, ("pc0",), source_options=src, progress=boom
        )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "corrupt, match",
    [
        (lambda d: (d / "labels.npy").unlink(), "labels.npy: missing"),
        (lambda d: (d / "dataset.json").write_text("{not json"), "not valid JSON"),
        (lambda d: np.save(d / "attributes.npy", np.zeros((200, 2), np.float32)), "attributes.npy"),
        (lambda d: _truncate(d / "verts.npy"), "verts.npy"),
        (
            lambda d: _edit_json(d, lambda m: m["counts"].update(meshes=199)),
            "content_hash|verts.npy",
        ),
        (lambda d: _edit_json(d, lambda m: m.pop("structure")), "structure"),
    ],
)
def test_corrupted_dirs_are_refused(pca_dataset, tmp_path, corrupt, match):
    d = _copy(pca_dataset, tmp_path)
    load_dataset(d)  # the copy itself is fine
    corrupt(d)
    with pytest.raises(DatasetError, match=match) as e:
        load_dataset(d)
    assert "rank3dgan prepare" in str(e.value)  # says how to fix it


def test_full_verify_catches_a_changed_vertex(pca_dataset, tmp_path):
    d = _copy(pca_dataset, tmp_path)
    v = np.load(d / "verts.npy", mmap_mode="r+")
    v[3, 4, 0] += 1.0
    v.flush()
    del v
    load_dataset(d)  # fast mode trusts verts.npy's shape
    with pytest.raises(DatasetError, match="verts.npy: contents changed"):
        load_dataset(d, verify="full")


def test_refuses_mismatched_shapes_even_with_consistent_hashes(pca_dataset, tmp_path):
    from rank3dgan.data.dataset import content_hash, file_sha256

    d = _copy(pca_dataset, tmp_path)
    np.save(d / "labels.npy", np.zeros(41, np.int8))  # one vertex short
    meta = json.loads((d / "dataset.json").read_text())
    meta["files"]["labels.npy"] = file_sha256(d / "labels.npy")
    meta["content_hash"] = content_hash(meta["files"])
    (d / "dataset.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match=r"labels.npy: expected int8 \(42,\)"):
        load_dataset(d)


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _edit_json(d, fn):
    meta = json.loads((d / "dataset.json").read_text())
    fn(meta)
    (d / "dataset.json").write_text(json.dumps(meta))
