"""Encoding, editing and transfer on the real data's quantile scale (editing issue), on a
planted generator whose attribute score is a known function of r alone: G(z, r) = a mesh of
the training set's PCA span, moved along the scorer's direction to the real score at quantile
(r + 1) / 2. Then r* of G(z, r) must be r, ``edit_to(R)`` must land at R, and a transfer must
give the target the reference's score while keeping the target's shape."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rank3dgan.trained.calibration import interp
from rank3dgan.trained.editing import edit_to, r_for_score, transfer_attribute
from rank3dgan.trained.scorer import user_of_quantile
from rank3dgan.training.calibration import fit_quantile_calibration

from planted import Planted


@pytest.fixture(scope="module")
def lite(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("editing") / "lite"
    return prepare_dataset("anny-body-lite", out, n_meshes=300, n_pairs=300, holdout=0.2, seed=3)


@pytest.fixture(scope="module")
def planted(lite, tmp_path_factory):
    """A 2-step cpu-body model on ``lite`` (its scorer is fitted on the real pairs) with G
    replaced by the planted one and the quantile calibration refitted to it."""
    from rank3dgan.models.basis import LinearBasis
    from rank3dgan.training import load_checkpoint, train

    overrides = dict(generator_output="basis:8", mlp_widths=(8,), latent_dim=8,
                     generator_widths=(8, 8, 8, 8), batch_size=4, pair_batch_size=2,
                     encoder_steps=0, eval_every=1000, sample_every=0,
                     calibration_codes=8)  # fmt: skip
    run = tmp_path_factory.mktemp("editing") / "run"
    host = load_checkpoint(train("cpu-body", lite.path, run, 2, overrides=overrides))
    assert host.on_quantile_scale  # the preset's slider is on the quantile scale
    scorer = host.scorer
    verts = torch.from_numpy(np.array(lite.verts[lite.mesh_split == 0], np.float32))
    basis = LinearBasis.fit(verts, 8)
    d = scorer.directions[0]  # (V, 3): the score's gradient in vertex space
    grid = torch.linspace(0, 1, scorer.sorted_scores.shape[1])

    def mesh_fn(z, r):
        base = basis.meshes(z[:, :8])  # (B, V, 3), linear in z
        target = interp(((r[:, 0] + 1) / 2).clamp(0, 1), grid, scorer.sorted_scores[0])
        shift = target - scorer.score(base)[:, 0]  # (B,)
        return base + shift[:, None, None] * d / d.square().sum()

    model = dataclasses.replace(host, generator=Planted(host, mesh_fn), refine_steps=300)
    cal, _ = fit_quantile_calibration(mesh_fn, scorer, 8, count=8, points=81)
    return dataclasses.replace(model, calibration=cal)


def _position(model, verts):
    return float(model.scorer.position(verts[None])[0, 0])


def test_a_generated_mesh_encodes_back_to_its_r(planted):
    z = planted.sample_latents(6, seed=1) * 0.5
    r = torch.tensor([-0.8, -0.5, -0.1, 0.2, 0.55, 0.85])[:, None]
    verts = planted.meshes(z, r)
    z_star, r_star = planted.encode(verts)
    assert (r_star - r).abs().max() < 0.1, (r_star.T, r.T)
    # z is refitted with r held: the round trip is close (the 8 PCA directions span it).
    rec = planted.meshes(z_star, r_star)
    assert (rec - verts).norm(dim=-1).mean() < 2e-3


def test_edit_to_lands_at_the_asked_quantile(planted):
    z = planted.sample_latents(2, seed=2) * 0.5
    verts = planted.meshes(z, torch.tensor([[-0.4], [0.7]]))
    for k in range(2):
        for to in (-0.7, 0.0, 0.6):
            out, info = edit_to(planted, verts[k], 0, to)
            assert info["position_after"] == pytest.approx(to, abs=0.05), info
            assert _position(planted, out) == pytest.approx(to, abs=0.05)


def test_transfer_gives_the_target_the_references_score(planted):
    z = planted.sample_latents(4, seed=3) * 0.5
    r = torch.tensor([[0.8], [-0.7], [0.3], [-0.2]])
    verts = planted.meshes(z, r)
    for ref, tgt in ((0, 1), (1, 0), (2, 3), (3, 2)):
        out, info = transfer_attribute(planted, verts[ref], verts[tgt], 0)
        s = planted.scorer.score(torch.stack((verts[ref], verts[tgt], out)))[:, 0]
        carried = float((s[2] - s[1]) / (s[0] - s[1]))
        assert 0.9 <= carried <= 1.1, (carried, info)
        # Only the attribute moved: the output is the target's shape at the reference's r.
        expected = planted.meshes(z[tgt : tgt + 1], r[ref : ref + 1])[0]
        assert (out - expected).norm(dim=-1).mean() < 3e-3


def test_the_search_finds_the_r_of_a_score_and_stops_at_the_ends(planted):
    z = planted.sample_latents(2, seed=4) * 0.5
    r = torch.zeros(2, 1)
    levels = planted.scorer.level(torch.tensor([[0.3], [0.9]]))[:, 0]
    found = r_for_score(planted, z, r, 0, levels)
    expected = user_of_quantile(torch.tensor([0.3, 0.9]))  # -0.435, 0.870
    torch.testing.assert_close(found, expected, atol=0.03, rtol=0)
    # A score beyond everything G can make: G's r stops at its end, +1.
    far = r_for_score(planted, z[:1], r[:1], 0, levels[1:] + 1e3)
    model_r = planted.calibration.to_model(far[:, None])
    assert float(model_r[0, 0]) == pytest.approx(1.0)
