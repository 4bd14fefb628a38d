"""The mean-FID section of ``evaluate``: several draws of the matched figure and its floor."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.evaluation.config import EvalConfig
from rank3dgan.evaluation.fid_section import fid_report
from rank3dgan.evaluation.frechet import mean_fid
from rank3dgan.evaluation.registry import EvaluationError


class _Identity:
    """A stand-in FCN whose features are the charts' pixels: (N, K, 3, 1, 2) -> (N, K, 6)."""

    def features(self, charts: torch.Tensor) -> torch.Tensor:
        return charts.reshape(charts.shape[0], charts.shape[1], -1)


def _charts(rng: np.random.Generator, n: int, shift: float = 0.0) -> torch.Tensor:
    return torch.from_numpy(rng.normal(shift, 1.0, (n, 2, 3, 1, 2)))


CFG = EvalConfig(kid_subsets=5, kid_subset_size=50)


def test_one_draw_is_the_slow_definition_and_more_draws_average_independent_splits():
    real, gen = _charts(np.random.default_rng(0), 120), _charts(np.random.default_rng(1), 200)
    one = fid_report(_Identity(), real, gen, EvalConfig(fid_draws=1, kid_subsets=5),
                     np.random.default_rng(7))  # fmt: skip
    rng = np.random.default_rng(7)  # the same draws, written out
    perm = rng.permutation(120)
    a, b = real.numpy()[perm[:60]].reshape(60, 2, 6), real.numpy()[perm[60:]].reshape(60, 2, 6)
    g = gen.numpy()[rng.choice(200, 60, replace=False)].reshape(60, 2, 6)
    assert one["mean_fid_matched"] == pytest.approx(mean_fid(g, a)["mean_fid"], rel=1e-12)
    assert one["mean_fid_real_floor"] == pytest.approx(mean_fid(b, a)["mean_fid"], rel=1e-12)
    assert one["mean_fid_matched_sd"] == 0.0 and one["fid_draws"] == 1
    many = fid_report(_Identity(), real, gen, CFG, np.random.default_rng(7))
    assert many["fid_draws"] == 8 and many["mean_fid_matched_sd"] > 0
    assert many["mean_fid_real_floor_sd"] > 0
    assert many["mean_fid"] == one["mean_fid"]  # all against all: no draw


def test_draws_shrink_the_noise_and_keep_a_shifted_set_apart():
    """Generated from the real distribution, the matched figure sits at its floor; shifted, far
    above it; and the mean of 8 draws varies less between seeds than a single draw does."""
    real = _charts(np.random.default_rng(0), 200)
    same, shifted = (
        _charts(np.random.default_rng(1), 256),
        _charts(np.random.default_rng(2), 256, 1.0),
    )

    def matched(gen, draws, seed):
        cfg = EvalConfig(fid_draws=draws, kid_subsets=5)
        return fid_report(_Identity(), real, gen, cfg, np.random.default_rng(seed))

    r = matched(same, 8, 0)
    assert abs(r["mean_fid_matched"] - r["mean_fid_real_floor"]) < 3 * r["mean_fid_real_floor_sd"]
    far = matched(shifted, 8, 0)
    assert far["mean_fid_matched"] > 5 * far["mean_fid_real_floor"]  # 6 shifted dims: ~6 + floor
    singles = [matched(same, 1, s)["mean_fid_matched"] for s in range(12)]
    means = [matched(same, 8, s)["mean_fid_matched"] for s in range(12)]
    assert np.std(means) < 0.6 * np.std(singles)


def test_no_draw_is_refused():
    real = _charts(np.random.default_rng(0), 20)
    with pytest.raises(EvaluationError, match="fid_draws must be at least 1"):
        fid_report(_Identity(), real, real, EvalConfig(fid_draws=0), np.random.default_rng(0))
