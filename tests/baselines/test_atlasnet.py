"""AtlasNet baseline: patch meshes, the metric box, a tiny training run and its checkpoint."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import trimesh

from rank3dgan.baselines.atlasnet import (
    AtlasNetConfig,
    AtlasNetModel,
    atlasnet_config,
    chamfer_loss,
    config_dict,
    denormalise,
    fit_box,
    normalise,
    patch_faces,
    patch_mesh,
    train_atlasnet,
    uv_grid,
)
from rank3dgan.baselines.common import BaselineError, read_baseline, save_baseline
from rank3dgan.geometry.pointcloud import chamfer

TINY = AtlasNetConfig(
    points=256,
    train_points=128,
    patches=4,
    encoder_widths=(16, 32),
    bottleneck=8,
    decoder_widths=(32, 16),
    ranker_widths=(16, 32),
    ranker_head=(16,),
    batch_size=8,
    lr=3e-3,
    ranker_steps=60,
    steps=60,
    grid=4,
    log_every=20,
)


def body_like_dataset(n: int = 32, seed: int = 0) -> SimpleNamespace:
    """Ellipsoids standing on the floor (about 1.7 m tall, off the origin) whose girth varies,
    with pairs labelled by volume; a quarter of meshes and pairs held out."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(2)
    unit, faces = np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64)
    girth = rng.uniform(0.6, 1.4, n)
    height = rng.uniform(0.9, 1.1, n)
    radii = np.stack([0.2 * girth, 0.85 * height, 0.12 * girth], axis=1)  # (N, 3) metres
    verts = (unit[None] * radii[:, None] + [0.3, 0.85, -0.2]).astype(np.float32)  # (N, V, 3)
    volume = radii.prod(axis=1)
    mesh_split = (np.arange(n) % 4 == 3).astype(np.uint8)
    i, j = np.triu_indices(n, 1)
    labels = (volume[i] > volume[j]).astype(np.int8)[:, None]  # (P, 1)
    split = (mesh_split[i] | mesh_split[j]).astype(np.uint8)
    pairs = SimpleNamespace(i=i.astype(np.int64), j=j.astype(np.int64), labels=labels, split=split)
    return SimpleNamespace(
        path="tiny-bodies",
        verts=verts,
        faces=faces,
        mesh_split=mesh_split,
        pairs=pairs,
        attribute_names=("volume",),
    )


@pytest.fixture(scope="module")
def dataset():
    return body_like_dataset()


@pytest.fixture(scope="module")
def trained(dataset):
    return train_atlasnet(dataset, TINY)


@pytest.fixture(scope="module")
def model(trained, dataset):
    state, record = trained
    return AtlasNetModel(state, dataset.attribute_names, config_dict(TINY), record)


def test_patch_faces_triangulate_a_disk_with_consistent_orientation():
    g, k = 5, 3
    verts, faces = patch_mesh(np.random.default_rng(0).normal(size=(k, g * g, 3)))
    assert verts.shape == (k * g * g, 3) and verts.dtype == np.float32
    assert faces.shape == (k * 2 * (g - 1) ** 2, 3) and faces.dtype == np.int64
    assert faces.min() == 0 and faces.max() == len(verts) - 1
    assert all(len(set(f)) == 3 for f in faces.tolist())
    for p in range(k):
        mine = faces[(faces >= p * g * g).all(axis=1) & (faces < (p + 1) * g * g).all(axis=1)]
        assert len(mine) == 2 * (g - 1) ** 2  # every face lies in one patch
        directed = [(f[a], f[(a + 1) % 3]) for f in mine.tolist() for a in range(3)]
        assert len(set(directed)) == len(directed)  # no directed edge twice: one orientation
        undirected = {tuple(sorted(e)) for e in directed}
        assert len(np.unique(mine)) - len(undirected) + len(mine) == 1  # a disk
        interior = [e for e in undirected if e in directed and e[::-1] in directed]
        boundary = len(undirected) - len(interior)
        assert boundary == 4 * (g - 1)  # the square's rim; every other edge both ways
    # counter-clockwise in uv: each triangle's signed uv area is positive
    uv = uv_grid(g)[patch_faces(g)]  # (F, 3, 2)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    np.testing.assert_allclose(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0], 1 / (g - 1) ** 2)


def test_patch_mesh_refuses_a_non_square_patch():
    with pytest.raises(BaselineError, match="square"):
        patch_mesh(np.zeros((2, 10, 3)))


def test_box_normalisation_is_an_exact_inverse_and_spans_the_training_points():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(5, 100, 3)) * [0.2, 0.9, 0.1] + [0.0, 0.9, 0.0]
    centre, half = fit_box(points)
    c, h = torch.tensor(centre), torch.tensor(half, dtype=torch.float64)
    x = torch.tensor(points)
    box = normalise(x, c, h)
    assert float(box.abs().max()) == pytest.approx(1 / 1.1)  # the largest side fills the box
    torch.testing.assert_close(denormalise(box, c, h), x, rtol=0, atol=1e-15)
    # one box for all: a mesh twice another's size stays twice its size
    torch.testing.assert_close(normalise(2 * x - c, c, h), 2 * box)


def test_train_returns_a_state_the_model_rebuilds(trained, dataset, model):
    state, record = trained
    assert {"box_centre", "box_half", "code_mean", "code_chol", "real_scores"} <= set(state)
    assert any(k.startswith("encoder.") for k in state) and any(
        k.startswith("ranker.") for k in state
    )
    assert record["steps"] == TINY.steps and record["ranker_steps"] == TINY.ranker_steps
    assert record["parameters"] > 0 and np.isfinite(record["final_chamfer"])
    assert model.latent_dim == TINY.bottleneck and model.step == TINY.steps + TINY.ranker_steps
    z = model.sample_latents(3, seed=0)
    meshes = model.mesh_list(z, torch.tensor([[-1.0], [0.0], [1.0]]))
    g, k = TINY.grid, TINY.patches
    assert len(meshes) == 3
    for verts, faces in meshes:
        assert verts.shape == (k * g * g, 3) and verts.dtype == np.float32
        assert faces.shape == (k * 2 * (g - 1) ** 2, 3) and faces.dtype == np.int64
        assert np.isfinite(verts).all()
    again = model.mesh_list(z, torch.tensor([[-1.0], [0.0], [1.0]]))
    for (v1, _), (v2, _) in zip(meshes, again):
        np.testing.assert_array_equal(v1, v2)
    pts = model.points(z, 0.5, count=101)
    assert pts.shape == (3, 101, 3)
    torch.testing.assert_close(pts, model.points(z, 0.5, count=101), rtol=0, atol=0)
    assert model.rank(pts).shape == (3, 1)


def test_state_survives_a_weights_only_round_trip(trained, dataset, model, tmp_path):
    state, record = trained
    path = save_baseline(
        tmp_path / "atlasnet.pt",
        "atlasnet",
        config_dict(TINY),
        state,
        dataset.attribute_names,
        record,
    )
    plain = torch.load(path, weights_only=True)  # tensors, numbers, strings, lists, dicts only
    assert plain["kind"] == "atlasnet"
    ckpt = read_baseline(path)
    again = AtlasNetModel(ckpt["state"], ckpt["attribute_names"], ckpt["config"], ckpt["record"])
    z = model.sample_latents(2, seed=3)
    np.testing.assert_array_equal(model.mesh_list(z, 0.2)[1][0], again.mesh_list(z, 0.2)[1][0])
    assert again.record == record


def test_chamfer_loss_equals_chamfer_in_value_and_gradient():
    gen = torch.Generator().manual_seed(0)
    a = torch.rand(3, 70, 3, generator=gen, dtype=torch.float64).requires_grad_(True)
    b = torch.rand(3, 50, 3, generator=gen, dtype=torch.float64)
    fast = chamfer_loss(a, b)
    (grad_fast,) = torch.autograd.grad(fast.sum(), a)
    slow = chamfer(a, b)
    (grad_slow,) = torch.autograd.grad(slow.sum(), a)
    torch.testing.assert_close(fast, slow, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(grad_fast, grad_slow, rtol=1e-7, atol=1e-10)


def test_training_is_deterministic_for_a_seed(trained, dataset):
    short = dataclasses.replace(TINY, ranker_steps=3, steps=3)
    first, _ = train_atlasnet(dataset, short)
    second, _ = train_atlasnet(dataset, short)
    for key in first:
        torch.testing.assert_close(first[key], second[key], rtol=0, atol=0, msg=key)


def test_decoded_points_keep_the_metric_scale(dataset, model):
    data = dataset.verts[dataset.mesh_split == 0].reshape(-1, 3)
    data_extent = data.max(axis=0) - data.min(axis=0)  # (3,) metres
    pts = model.points(model.sample_latents(16, seed=1), 0.0, count=500).reshape(-1, 3).numpy()
    extent = pts.max(axis=0) - pts.min(axis=0)
    assert np.all(extent > data_extent / 2) and np.all(extent < data_extent * 2)
    centre = (data.max(axis=0) + data.min(axis=0)) / 2
    assert np.abs(pts.mean(axis=0) - centre).max() < 0.25 * data_extent.max()


def test_r_moves_the_girth_it_was_ranked_by(model):
    """Volume here varies with girth (x and z radii): an independent measure of the cloud, not
    the model's own ranker, must grow with r."""
    z = model.sample_latents(16, seed=2)

    def girth(r: float) -> float:
        p = model.points(z, r, count=300)  # (B, P, 3)
        return float((p[..., [0, 2]] - p[..., [0, 2]].mean(1, keepdim=True)).norm(dim=-1).mean())

    assert girth(1.0) > 1.2 * girth(-1.0)


def test_the_ranker_learns_the_held_out_pairs(trained):
    _, record = trained
    assert record["holdout_pair_accuracy"]["volume"] > 0.8


def test_encode_points_gives_latents_of_the_encoder_codes(dataset, model):
    x = torch.from_numpy(dataset.verts[:4])  # the vertices of an icosphere: an even cloud
    z, r = model.encode_points(x)
    assert z.shape == (4, TINY.bottleneck) and r.shape == (4, 1)
    assert (r.abs() <= 1).all()
    torch.testing.assert_close(model.codes(z), model.encoder(model._box(x)), atol=1e-4, rtol=1e-4)


def test_config_round_trips_and_refuses_unknown_keys():
    assert atlasnet_config(config_dict(TINY)) == TINY
    listed = {**config_dict(TINY), "encoder_widths": [16, 32]}  # as read from JSON
    assert atlasnet_config(listed) == TINY
    with pytest.raises(BaselineError, match="unknown atlasnet setting.*patchez"):
        atlasnet_config({"patchez": 3})


def test_inconsistent_point_counts_are_refused(dataset):
    with pytest.raises(BaselineError, match="train_points"):
        train_atlasnet(dataset, dataclasses.replace(TINY, train_points=512))
