"""The linear baseline: a planted direction is recovered, sliders land on the real score
quantiles, directions can be made orthogonal, and encode / generate invert each other."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.baselines.common import BaselineError
from rank3dgan.baselines.linear import (
    LinearConfig,
    LinearSlider,
    fit_pca,
    place_codes,
    slider_directions,
    train_linear,
)

from planted import planted_dataset


def model_of(data, **config):
    state, record = train_linear(data, LinearConfig(**config))
    return LinearSlider(state, data.attribute_names, {}, record), record


def test_planted_direction_is_recovered():
    data, gradient = planted_dataset()
    model, record = model_of(data, l2=1e-4)
    # The score's gradient in vertex space: B^T (w / s).
    w = (model.rankers[0] / model.std) @ model.basis
    cosine = float(w @ torch.as_tensor(gradient[0], dtype=torch.float32)) / float(
        w.norm() * np.linalg.norm(gradient[0])
    )
    assert cosine > 0.99
    assert record["components"] == 8
    assert record["holdout_pair_accuracy"]["a0"] > 0.97


def test_k_follows_the_explained_variance():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 5)) * np.array([10.0, 3.0, 1.0, 0.1, 0.01])
    x = x @ np.linalg.qr(rng.normal(size=(20, 5)))[0].T
    _, basis, std, explained = fit_pca(x, 0.9, 50)
    assert len(std) == 1 and explained[-1] >= 0.9
    _, basis, std, explained = fit_pca(x, 1.0, 50)
    assert len(std) == 5  # never more than the data span
    np.testing.assert_allclose(basis @ basis.T, np.eye(5), atol=1e-10)


def test_slider_lands_on_the_real_score_quantiles():
    data, _ = planted_dataset()
    model, _ = model_of(data)
    z = model.sample_latents(50, seed=3)
    for r in (-1.0, -0.5, 0.0, 0.5, 1.0):
        codes = model.codes(z, r)
        scores = (codes @ model.rankers.T)[:, 0]
        expected = torch.quantile(model.real_scores[:, 0], (r + 1) / 2)
        torch.testing.assert_close(scores, expected.expand(50), atol=1e-4, rtol=1e-4)


def test_orthogonal_directions_leave_the_other_scores_alone():
    data, _ = planted_dataset(attributes=2, seed=4)
    plain, _ = model_of(data)
    ortho, _ = model_of(data, orthogonal=True)
    z = ortho.sample_latents(20, seed=0)
    low = ortho.codes(z, torch.tensor([[-1.0, 0.2]]).expand(20, 2))
    high = ortho.codes(z, torch.tensor([[1.0, 0.2]]).expand(20, 2))
    d_scores = (high - low) @ ortho.rankers.T
    assert float(d_scores[:, 1].abs().max()) < 1e-3 and float(d_scores[:, 0].min()) > 0
    # Both settings reach every target score; the orthogonal move is along w_a's own residual.
    d = slider_directions(ortho.rankers.double().numpy(), True)
    assert abs(d[0] @ ortho.rankers[1].double().numpy()) < 1e-8
    both = plain.codes(z, torch.tensor([[0.5, -0.5]]).expand(20, 2)) @ plain.rankers.T
    assert torch.allclose(both[:, 1], both[:1, 1].expand(20), atol=1e-4)


def test_place_codes_solves_all_targets():
    g = torch.Generator().manual_seed(0)
    w = torch.randn(3, 10, generator=g)
    codes = torch.randn(5, 10, generator=g)
    targets = torch.randn(5, 3, generator=g)
    out = place_codes(codes, w, w, targets)
    torch.testing.assert_close(out @ w.T, targets, atol=1e-5, rtol=1e-5)


def test_encode_then_generate_returns_the_mesh():
    data, _ = planted_dataset()
    model, _ = model_of(data)
    x = torch.as_tensor(data.verts[:10])
    z, r = model.encode(x)
    assert r.shape == (10, 1) and float(r.abs().max()) <= 1.0
    torch.testing.assert_close(model.meshes(z, r), x, atol=2e-4, rtol=0)


def test_no_pairs_is_a_clear_error():
    data, _ = planted_dataset()
    data.pairs.split[:] = 1  # every pair held out: nothing to train on
    with pytest.raises(BaselineError, match="no training pairs"):
        train_linear(data, LinearConfig())
