"""The distribution report tells collapse from coverage, through the path `compare.py` and
`benchmarks/diversity.py` use (``distribution_report``): a "generator" that returns only the
10 training meshes nearest the mean fails COV and 1-NNA, other real meshes pass, and the same
holds for the Chamfer distance used for systems in their own topology and for mean-FID."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.evaluation.sample_distribution import chamfer_distances, distribution_report


class MeshSet:
    """A stand-in system whose samples cycle through fixed meshes (r is ignored)."""

    attribute_names = ("weight",)

    def __init__(self, verts: np.ndarray, faces: np.ndarray, fixed_topology: bool = True):
        self.verts, self.faces, self.fixed_topology = verts, faces, fixed_topology

    def sample_latents(self, count: int, seed: int | None = None) -> torch.Tensor:
        return torch.arange(count, dtype=torch.float32)[:, None] + 1000 * (seed or 0)

    def mesh_list(self, z: torch.Tensor, r: torch.Tensor):
        index = z[:, 0].long() % len(self.verts)
        return [(self.verts[i], self.faces) for i in index.tolist()]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    root = tmp_path_factory.mktemp("dist")
    return prepare_dataset("anny-body-lite", root / "lite", n_meshes=240, n_pairs=40,
                           attributes=("weight",), holdout=0.3, seed=3)  # fmt: skip


def collapsed_and_real(dataset):
    train = np.flatnonzero(dataset.mesh_split == 0)
    verts = np.asarray(dataset.verts[train], np.float32)
    far = np.linalg.norm(verts - verts.mean(0), axis=-1).mean(-1)
    collapsed = verts[np.argsort(far)[:10]]
    # Real meshes the report does not draw as its "other real" set, in a fixed shuffle.
    shuffled = verts[np.random.default_rng(11).permutation(len(verts))]
    return collapsed, shuffled


def test_collapse_fails_and_real_meshes_pass_per_vertex(dataset):
    collapsed, real = collapsed_and_real(dataset)
    faces = np.asarray(dataset.faces)
    bad = distribution_report(MeshSet(collapsed, faces), dataset, samples=72)
    good = distribution_report(MeshSet(real, faces), dataset, samples=72)
    assert bad["distance"] == good["distance"] == "per-vertex" and bad["samples"] == 72
    assert bad["generated"]["cov"] <= 10 / 72 and bad["generated"]["one_nna"] > 0.8
    assert good["generated"]["cov"] >= 0.45 and good["generated"]["one_nna"] < 0.62
    # The ceiling row is real against real in both reports, on the same held-out meshes.
    assert bad["real"] == good["real"]
    assert good["real"]["cov"] >= 0.45 and good["real"]["one_nna"] < 0.62
    assert bad["generated"]["mmd_mm"] > 1.2 * good["generated"]["mmd_mm"]


def test_collapse_fails_by_chamfer_too(dataset):
    collapsed, real = collapsed_and_real(dataset)
    faces = np.asarray(dataset.faces)
    kw = dict(samples=40, points=256)
    bad = distribution_report(MeshSet(collapsed, faces, fixed_topology=False), dataset, **kw)
    good = distribution_report(MeshSet(real, faces, fixed_topology=False), dataset, **kw)
    assert bad["distance"] == "chamfer" and bad["points"] == 256
    assert bad["generated"]["cov"] <= 10 / 40 and bad["generated"]["one_nna"] > 0.75
    assert good["generated"]["cov"] >= 0.4 and good["generated"]["one_nna"] < 0.68


def test_mean_fid_of_the_same_samples_sees_the_collapse(dataset):
    from rank3dgan.evaluation.fcn import train_fcn

    net, _ = train_fcn(dataset.path, None, steps=10)
    collapsed, real = collapsed_and_real(dataset)
    faces = np.asarray(dataset.faces)
    bad = distribution_report(MeshSet(collapsed, faces), dataset, samples=40, fcn=net)
    good = distribution_report(MeshSet(real, faces), dataset, samples=40, fcn=net)
    assert bad["mean_fid"]["generated"] > 1.5 * good["mean_fid"]["generated"]
    assert bad["mean_fid"]["real"] == pytest.approx(good["mean_fid"]["real"])


def test_chamfer_distance_matches_a_slow_reference():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(3, 20, 3)), rng.normal(size=(4, 20, 3))
    slow = np.empty((3, 4))
    for i in range(3):
        for j in range(4):
            d = np.linalg.norm(a[i][:, None] - b[j][None], axis=-1)
            slow[i, j] = (d.min(1).mean() + d.min(0).mean()) / 2 * 1000
    fast = chamfer_distances(torch.from_numpy(a).float(), torch.from_numpy(b).float())
    np.testing.assert_allclose(fast, slow, rtol=1e-4)


def test_too_few_meshes_is_a_clear_error(dataset):
    import dataclasses

    split = np.zeros_like(dataset.mesh_split)
    split[:2] = 1
    small = dataclasses.replace(dataset, mesh_split=split)
    with pytest.raises(EvaluationError, match="at least 4"):
        distribution_report(MeshSet(dataset.verts[:3], dataset.faces), small)
