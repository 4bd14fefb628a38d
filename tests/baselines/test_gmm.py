"""The Gaussian-mixture baseline: z draws from the fitted mixture, the slider lands on the real
score quantiles, encode / generate invert each other, and random r gives the data's spread."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from rank3dgan.baselines.common import BaselineError, real_score_quantiles
from rank3dgan.baselines.gmm import GMMConfig, MixtureSlider, gmm_config, train_gmm

from planted import planted_dataset


def clustered_dataset(n=600, verts=20, seed=0):
    """Two well-separated clusters of meshes in a 4-d subspace (a bimodal shape space)."""
    data, _ = planted_dataset(n=n, dims=4, verts=verts, seed=seed)
    rng = np.random.default_rng(seed)
    x = data.verts.reshape(n, -1).astype(np.float64)
    direction = np.linalg.qr(rng.normal(size=(x.shape[1], 1)))[0][:, 0]
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    x = x + 20.0 * side[:, None] * direction  # clusters 40 apart, spread ~2 within
    data.verts = x.reshape(n, verts, 3).astype(np.float32)
    return data, direction, side


def model_of(data, **config):
    state, record = train_gmm(data, GMMConfig(**config))
    return MixtureSlider(state, data.attribute_names, {}, record), record


def test_samples_follow_the_mixture_not_one_gaussian():
    data, direction, _ = clustered_dataset()
    model, record = model_of(data, mixture_components=2)
    assert record["mixture_components"] == 2
    z = model.sample_latents(400, seed=0)
    codes = model.mixture_codes(z)
    verts = model.mean + (codes * model.std) @ model.basis  # (B, 3V)
    along = (verts.double().numpy() - data.verts.reshape(len(data.verts), -1).mean(0)) @ direction
    # Real meshes sit at +-20 along the planted direction; one Gaussian would fill the gap.
    assert np.mean(np.abs(np.abs(along) - 20.0) < 6.0) > 0.95
    assert 0.35 < np.mean(along > 0) < 0.65


def test_latents_are_deterministic_and_sized():
    data, _ = planted_dataset()
    model, _ = model_of(data)
    assert model.latent_dim == len(model.std) + 1
    z = model.sample_latents(8, seed=3)
    a, b = model.meshes(z, 0.3), model.meshes(z.clone(), 0.3)
    assert torch.equal(a, b)


def test_slider_lands_on_the_real_score_quantiles():
    data, _ = planted_dataset()
    model, _ = model_of(data)
    z = model.sample_latents(16, seed=0)
    for r in (-0.9, 0.0, 0.7):
        scores = model.rank(model.meshes(z, r))
        target = real_score_quantiles(model.real_scores, torch.full((16, 1), (r + 1) / 2))
        torch.testing.assert_close(scores, target, atol=1e-3, rtol=1e-3)


def test_encode_then_generate_returns_the_mesh():
    data, _ = planted_dataset()
    model, _ = model_of(data)
    verts = torch.as_tensor(data.verts[:10])
    z, r = model.encode(verts)
    assert z.shape == (10, model.latent_dim)
    assert float(r.abs().max()) <= 1.0
    torch.testing.assert_close(model.meshes(z, r), verts, atol=1e-4, rtol=0)


def test_random_r_gives_the_datas_spread_of_the_score():
    data, _ = planted_dataset(n=800)
    model, _ = model_of(data)
    z = model.sample_latents(600, seed=1)
    r = torch.rand(600, 1, generator=torch.Generator().manual_seed(2)) * 2 - 1
    scores = model.rank(model.meshes(z, r))[:, 0].numpy()
    real = model.real_scores[:, 0].numpy()
    for q in (10, 25, 50, 75, 90):
        assert abs(np.percentile(scores, q) - np.percentile(real, q)) < 0.15 * real.std()


def test_bad_settings_are_clear_errors():
    with pytest.raises(BaselineError, match="unknown gmm setting"):
        gmm_config({"components": 3})
    data, _ = planted_dataset(n=50)
    with pytest.raises(BaselineError, match="mixture_components"):
        train_gmm(data, GMMConfig(mixture_components=100))
    with pytest.raises(BaselineError, match="covariance"):
        train_gmm(data, GMMConfig(covariance="tied-ish"))
    data.pairs = SimpleNamespace(
        i=np.zeros(0, int), j=np.zeros(0, int), labels=np.zeros((0, 1), np.int8),
        split=np.zeros(0, np.uint8),
    )  # fmt: skip
    with pytest.raises(BaselineError, match="pairs"):
        train_gmm(data, GMMConfig())
