"""Chart normalisation: the fitted ChartNormalizer (its one home)."""

from __future__ import annotations

import pytest
import torch

from rank3dgan.charts.normalize import STAT_EPS, ChartNormalizer


def test_a_flat_chart_gets_the_std_floor():
    for mode in ("dataset", "residual"):
        flat = ChartNormalizer.fit(torch.ones(3, 2, 3, 4, 4), mode)
        torch.testing.assert_close(flat.std, torch.full((2,), STAT_EPS), rtol=0, atol=0)


def test_fitting_nothing_or_an_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="no charts"):
        ChartNormalizer.fit(torch.zeros(0, 2, 3, 8, 8), "dataset")
    with pytest.raises(ValueError, match="one of"):
        ChartNormalizer.fit(torch.zeros(2, 2, 3, 8, 8), "per-mesh")


def test_normalizers_invert_and_standardise():
    g = torch.Generator().manual_seed(0)
    charts = torch.randn(10, 3, 3, 8, 8, generator=g) * torch.tensor([1.0, 2.0, 3.0])[:, None,
             None, None] + 5.0  # fmt: skip
    dataset = ChartNormalizer.fit(charts, "dataset")
    x = dataset.normalize(charts)
    torch.testing.assert_close(dataset.denormalize(x), charts)
    torch.testing.assert_close(x.mean(dim=(0, 3, 4)), torch.zeros(3, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(x.std(dim=(0, 2, 3, 4), correction=0), torch.ones(3))
    residual = ChartNormalizer.fit(charts, "residual")
    x = residual.normalize(charts)
    assert residual.mean.shape == (3, 3, 8, 8)
    torch.testing.assert_close(residual.denormalize(x), charts)
    torch.testing.assert_close(residual.mean, charts.mean(0))  # the mean chart, pixel by pixel
    torch.testing.assert_close(residual.generator_offset, residual.mean / residual.std[:, None,
                               None, None])  # fmt: skip
    assert dataset.generator_offset is None
    torch.testing.assert_close(x.mean(0), torch.zeros(3, 3, 8, 8), atol=1e-5, rtol=0)
    torch.testing.assert_close(x.std(dim=(0, 2, 3, 4), correction=0), torch.ones(3))
    # The state round trip, and a stored normaliser of the retired era (global_scale off).
    state = residual.state()
    back = ChartNormalizer.from_state({**state, "global_scale": False})
    torch.testing.assert_close(back.normalize(charts), x, rtol=0, atol=0)


@pytest.mark.parametrize("mode", ["dataset", "residual"])
def test_fitting_on_meshes_gives_the_statistics_of_their_charts(
    mode, sphere_mesh, sphere_structure
):
    """fit_meshes (no charts made, one pass) against fit on the charts W @ verts themselves,
    on meshes of a real flattening, with a subset of rows and chunks that do not divide it."""
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.geometry.torch_ops import sample_charts, to_torch_sparse

    verts, faces = sphere_mesh
    n = 8
    w = to_torch_sparse(build_chart_operators(verts, faces, sphere_structure, n).sampling, "cpu")
    g = torch.Generator().manual_seed(1)
    base = torch.from_numpy(verts).float()
    meshes = base * (1 + 0.3 * torch.rand(23, 1, 3, generator=g)) + 0.05 * torch.randn(
        23, *base.shape, generator=g
    )
    rows = torch.tensor([0, 2, 3, 5, 7, 11, 13, 17, 19, 22])
    slow = ChartNormalizer.fit(sample_charts(w, meshes[rows], n), mode, target_std=0.5)
    fast = ChartNormalizer.fit_meshes(w, meshes, rows, n, mode, chunk=3, target_std=0.5)
    assert fast.mode == slow.mode and fast.mean.shape == slow.mean.shape
    torch.testing.assert_close(fast.mean, slow.mean, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fast.std, slow.std, rtol=1e-5, atol=0)
    with pytest.raises(ValueError, match="no charts"):
        ChartNormalizer.fit_meshes(w, meshes, rows[:0], n, mode)
