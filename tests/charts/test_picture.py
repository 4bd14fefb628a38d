"""Tests of the false-colour chart picture (rank3dgan.charts.picture)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from rank3dgan.charts.picture import chart_picture, save_chart_png


def _charts(count: int = 5, n: int = 32, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(count, 3, n, n))


def test_shape_dtype_and_default_enlargement():
    image = chart_picture(_charts(5, 32))  # 3 columns, 2 rows, 3x enlargement
    assert image.dtype == np.uint8
    assert image.shape == (2 * 96 + 1, 3 * 96 + 2, 3)
    assert chart_picture(_charts(1, 64)).shape == (128, 128, 3)  # 64 -> 2x: at least 96 px
    assert chart_picture(_charts(4, 8), cols=4, scale=1).shape == (8, 8 * 4 + 3, 3)


def test_false_colour_is_minmax_over_all_charts_with_nearest_upscaling():
    charts = _charts(3, 4)
    image = chart_picture(charts, cols=3, scale=2)  # (8, 26, 3)
    low = charts.min(axis=(0, 2, 3))
    high = charts.max(axis=(0, 2, 3))
    for k in range(3):
        tile = image[:, k * 9 : k * 9 + 8]  # (8, 8, 3)
        expected = np.round(255 * (charts[k].transpose(1, 2, 0) - low) / (high - low))
        np.testing.assert_array_equal(tile[::2, ::2], expected)  # one sample per block
        np.testing.assert_array_equal(tile[1::2, 1::2], expected)  # blocks are constant
    assert (image[:, 8] == 255).all() and (image[:, 17] == 255).all()  # 1-px separators
    # The global range is reached: each channel's extremes map to 0 and 255 somewhere.
    assert (image.reshape(-1, 3).min(axis=0) == 0).all()


def test_empty_cells_white_nan_black_constant_mid_grey():
    charts = _charts(3, 4)
    charts[0, :, 0, 0] = np.nan
    charts[:, 2] = 7.0  # a constant z coordinate
    image = chart_picture(charts, cols=2, scale=1)
    assert image.shape == (9, 9, 3)
    assert (image[5:, 5:] == 255).all()  # the fourth cell is empty
    np.testing.assert_array_equal(image[0, 0], [0, 0, 0])
    assert (image[1:4, 1:4, 2] == 128).all()


def test_accepts_torch_and_single_chart():
    torch = pytest.importorskip("torch")
    charts = _charts(2, 8)
    a = chart_picture(torch.as_tensor(charts))
    np.testing.assert_array_equal(a, chart_picture(charts))
    assert chart_picture(charts[0]).shape == chart_picture(charts[:1]).shape


@pytest.mark.parametrize("shape", [(2, 2, 8, 8), (8, 8), (0, 3, 8, 8), (2, 3, 0, 8)])
def test_bad_shapes_name_the_expected_one(shape):
    with pytest.raises(ValueError, match=r"\(K, 3, n, n\)"):
        chart_picture(np.zeros(shape))


def test_bad_layout_arguments():
    with pytest.raises(ValueError, match="cols and scale"):
        chart_picture(_charts(2, 8), cols=0)


def test_save_chart_png_round_trips_and_leaves_no_temp_file(tmp_path):
    charts = _charts(4, 16)
    path = save_chart_png(charts, tmp_path / "charts.png")
    np.testing.assert_array_equal(np.asarray(Image.open(path)), chart_picture(charts))
    assert [p.name for p in tmp_path.iterdir()] == ["charts.png"]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        save_chart_png(charts, tmp_path / "missing" / "charts.png")
    with pytest.raises(ValueError, match=r"\(K, 3, n, n\)"):
        save_chart_png(charts[:, :2], tmp_path / "bad.png")
    assert [p.name for p in tmp_path.iterdir()] == ["charts.png"]
