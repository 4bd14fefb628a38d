"""Chart normalisation: the numpy/torch core and the fitted ChartNormalizer (its one home)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.charts.normalize import (
    STAT_EPS,
    ChartNormalizer,
    chart_statistics,
    denormalize_charts,
    normalize_charts,
)


def test_normalisation_round_trip():
    rng = np.random.default_rng(0)
    charts = rng.normal(size=(2, 5, 3, 8, 8)) * 3 + 1
    norm, mean, std = normalize_charts(charts)
    np.testing.assert_allclose(norm.mean(axis=(-1, -2)), 0, atol=1e-12)
    np.testing.assert_allclose(norm.std(axis=(-1, -2, -3)), 1, atol=1e-12)
    np.testing.assert_allclose(denormalize_charts(norm, mean, std), charts, atol=1e-12)
    m2, s2 = chart_statistics(charts)
    np.testing.assert_array_equal(m2, mean)
    np.testing.assert_array_equal(s2, std)


def test_numpy_and_torch_cores_agree():
    rng = np.random.default_rng(1)
    charts = rng.normal(size=(3, 4, 3, 8, 8)) * 2 + 0.5
    norm, mean, std = normalize_charts(charts)
    t_norm, t_mean, t_std = normalize_charts(torch.from_numpy(charts))
    assert isinstance(t_norm, torch.Tensor)
    np.testing.assert_allclose(t_mean.numpy(), mean, rtol=1e-12, atol=0)
    np.testing.assert_allclose(t_std.numpy(), std, rtol=1e-12, atol=0)
    np.testing.assert_allclose(t_norm.numpy(), norm, rtol=1e-12, atol=1e-12)
    back = denormalize_charts(t_norm, t_mean, t_std).numpy()
    np.testing.assert_allclose(back, charts, rtol=0, atol=1e-12)


def test_a_flat_chart_gets_the_std_floor():
    charts = np.ones((1, 2, 3, 4, 4))
    _, std = chart_statistics(charts)
    np.testing.assert_array_equal(std, np.full((1, 2), STAT_EPS))
    _, t_std = chart_statistics(torch.ones(1, 2, 3, 4, 4))
    torch.testing.assert_close(t_std, torch.full((1, 2), STAT_EPS), rtol=0, atol=0)


def test_per_mesh_mode_is_the_core_with_each_charts_own_statistics():
    g = torch.Generator().manual_seed(2)
    charts = torch.randn(6, 2, 3, 8, 8, generator=g) * 3 + 1
    per_mesh = ChartNormalizer.fit(charts, "per-mesh", global_scale=True)
    x, log_scale = per_mesh.normalize(charts)
    expected, _, own_std = normalize_charts(charts)
    torch.testing.assert_close(x, expected, rtol=0, atol=0)
    torch.testing.assert_close(log_scale, torch.log(own_std / per_mesh.std))


def test_fitting_nothing_is_refused():
    with pytest.raises(ValueError, match="no charts"):
        ChartNormalizer.fit(torch.zeros(0, 2, 3, 8, 8), "dataset")


def test_normalizers_invert_and_standardise():
    g = torch.Generator().manual_seed(0)
    charts = torch.randn(10, 3, 3, 8, 8, generator=g) * torch.tensor([1.0, 2.0, 3.0])[:, None,
             None, None] + 5.0  # fmt: skip
    dataset = ChartNormalizer.fit(charts, "dataset")
    x, log_scale = dataset.normalize(charts)
    assert log_scale is None
    torch.testing.assert_close(dataset.denormalize(x), charts)
    torch.testing.assert_close(x.mean(dim=(0, 3, 4)), torch.zeros(3, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(x.std(dim=(0, 2, 3, 4), correction=0), torch.ones(3))
    residual = ChartNormalizer.fit(charts, "residual")
    x, log_scale = residual.normalize(charts)
    assert log_scale is None and residual.mean.shape == (3, 3, 8, 8)
    torch.testing.assert_close(residual.denormalize(x), charts)
    torch.testing.assert_close(residual.mean, charts.mean(0))  # the mean chart, pixel by pixel
    torch.testing.assert_close(residual.generator_offset, residual.mean / residual.std[:, None,
                               None, None])  # fmt: skip
    assert dataset.generator_offset is None
    torch.testing.assert_close(x.mean(0), torch.zeros(3, 3, 8, 8), atol=1e-5, rtol=0)
    torch.testing.assert_close(x.std(dim=(0, 2, 3, 4), correction=0), torch.ones(3))
    per_mesh = ChartNormalizer.fit(charts, "per-mesh", global_scale=True)
    x, log_scale = per_mesh.normalize(charts)
    torch.testing.assert_close(x.mean(dim=(-1, -2)), torch.zeros(10, 3, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(x.std(dim=(-1, -2, -3), correction=0), torch.ones(10, 3))
    back = per_mesh.denormalize(x, log_scale) - per_mesh.mean[:, :, None, None]
    own = charts - charts.mean(dim=(-1, -2), keepdim=True)
    torch.testing.assert_close(back, own, atol=1e-4, rtol=1e-4)
