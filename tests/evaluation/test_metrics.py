"""Metrics on cases with known answers (issue 6)."""

from __future__ import annotations

import numpy as np
import pytest

from rank3dgan.evaluation.control import (
    data_spread,
    dynamic_range,
    leakage,
    monotonic_rate,
    spearman,
    sweep_spearman,
)
from rank3dgan.evaluation.distribution import mesh_distances, mmd_cov, nearest_real, one_nna
from rank3dgan.evaluation.estimators import (
    RidgeEstimator,
    geometric_measures,
    mesh_height,
    mesh_volume,
)
from rank3dgan.evaluation.frechet import fid, frechet_distance, kid, mean_fid
from rank3dgan.evaluation.ranking import ranking_accuracy
from rank3dgan.evaluation.registry import (
    EvaluationError,
    calc_metric,
    get_metric,
    is_valid_metric,
    list_metrics,
)


def test_registry_lists_and_runs_metrics():
    for name in (
        "fid",
        "mean_fid",
        "kid",
        "mmd_cov",
        "one_nna",
        "sweep_spearman",
        "ranking_accuracy",
    ):
        assert is_valid_metric(name)
    assert list_metrics() == sorted(list_metrics())
    out = calc_metric("sweep_spearman", r=np.arange(4.0), measured=np.arange(8.0).reshape(2, 4))
    assert out["metric"] == "sweep_spearman" and out["rho_mean"] == 1.0 and out["seconds"] >= 0
    with pytest.raises(EvaluationError, match="unknown metric 'nope'"):
        get_metric("nope")


def test_frechet_distance_closed_form():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 6))
    sigma = a @ a.T + np.eye(6)
    mu = rng.normal(size=6)
    assert frechet_distance(mu, sigma, mu, sigma) == pytest.approx(0.0, abs=1e-8)
    # Diagonal covariances: |mu_a - mu_b|^2 + sum (sqrt(s_a) - sqrt(s_b))^2.
    s_a, s_b = np.array([1.0, 4.0, 9.0]), np.array([4.0, 1.0, 0.0])
    mu_a, mu_b = np.zeros(3), np.array([1.0, 2.0, 2.0])
    expected = 9.0 + np.sum((np.sqrt(s_a) - np.sqrt(s_b)) ** 2)
    assert frechet_distance(mu_a, np.diag(s_a), mu_b, np.diag(s_b)) == pytest.approx(expected)


def test_fid_of_a_set_with_itself_is_zero_and_shifted_gaussians_match():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4000, 4))
    assert fid(x, x)["fid"] == pytest.approx(0.0, abs=1e-8)
    shift = np.array([1.0, -2.0, 0.5, 0.0])
    y = rng.normal(size=(4000, 4)) * 2.0 + shift
    # Closed form for N(0, I) vs N(shift, 4 I): |shift|^2 + D (1 - 2)^2.
    assert fid(x, y)["fid"] == pytest.approx(shift @ shift + 4.0, rel=0.05)
    per_chart = mean_fid(np.stack([x, x], 1), np.stack([x, y], 1))
    assert per_chart["per_chart"][0] == pytest.approx(0.0, abs=1e-8)
    assert per_chart["mean_fid"] == pytest.approx(0.5 * (shift @ shift + 4.0), rel=0.05)
    with pytest.raises(EvaluationError, match="feature sizes differ"):
        fid(x, y[:, :3])


def test_kid_near_zero_for_one_distribution_and_positive_when_shifted():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(300, 8)), rng.normal(size=(300, 8))
    same = kid(a, b, num_subsets=20, max_subset_size=100)
    assert abs(same["kid"]) < 4 * same["kid_se"] + 1e-3
    shifted = kid(a, b + 1.0, num_subsets=20, max_subset_size=100)
    assert shifted["kid"] > 10 * shifted["kid_se"] > 0
    per_chart = kid(np.stack([a, a], 1), np.stack([b, b + 1.0], 1), num_subsets=5)
    assert per_chart["kid"] > same["kid"]


def test_mesh_distances_match_a_loop():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(3, 10, 3)), rng.normal(size=(4, 10, 3))
    d = mesh_distances(a, b)
    slow = [[np.linalg.norm(p - q, axis=1).mean() * 1000 for q in b] for p in a]
    np.testing.assert_allclose(d, slow, rtol=1e-5)


def test_one_nna_half_for_one_distribution_one_for_disjoint():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(200, 5, 3)), rng.normal(size=(200, 5, 3))
    same = one_nna(mesh_distances(a, a), mesh_distances(a, b), mesh_distances(b, b))
    assert abs(same["one_nna"] - 0.5) < 0.08
    c = b + 100.0
    apart = one_nna(mesh_distances(a, a), mesh_distances(a, c), mesh_distances(c, c))
    assert apart["one_nna"] == 1.0
    identical = one_nna(mesh_distances(a, a), mesh_distances(a, a), mesh_distances(a, a))
    assert identical["one_nna"] == 0.0  # exact copies: every nearest neighbour is the twin


def test_mmd_cov_and_nearest():
    real = np.zeros((4, 2, 3))
    real[:, :, 0] = np.arange(4)[:, None]  # meshes 0, 1, 2, 3 m apart along x
    gen = real[[0, 0, 1]] + np.array([0.0, 0.0, 0.001])  # 1 mm above real 0, 0, 1
    out = mmd_cov(mesh_distances(gen, real))
    assert out["cov"] == 0.5
    # Real 0 and 1: 1 mm; real 2: 1000 mm (+1 mm^2 in quadrature); real 3: 2000 mm.
    expected = (1 + 1 + np.hypot(1000, 1) + np.hypot(2000, 1)) / 4
    assert out["mmd_mm"] == pytest.approx(expected)
    assert nearest_real(mesh_distances(gen, real))["mean_mm"] == pytest.approx(1.0)


def test_spearman_and_sweep_metrics():
    r = np.linspace(-1, 1, 7)
    assert spearman(r, np.exp(3 * r)) == pytest.approx(1.0)
    assert spearman(r, -(r**3)) == pytest.approx(-1.0)
    assert spearman(r, np.ones(7)) == 0.0
    measured = np.stack([r, 2 * r + 1, np.r_[r[:3], r[2], r[4:]]])  # last has one flat step
    s = sweep_spearman(r, measured)
    assert s["rho"][:2] == [1.0, 1.0] and s["rho_sd"] > 0
    mono = monotonic_rate(r, measured)
    assert mono["monotonic_rate"] == pytest.approx(17 / 18)
    assert mono["monotonic_latents"] == pytest.approx(2 / 3)
    dr = dynamic_range(np.stack([r, 2 * r]), data_spread(np.linspace(0, 4, 101), 0, 100))
    assert dr["dynamic_range"] == pytest.approx((2 + 4) / 2 / 4)
    lk = leakage(r, {"flat": np.ones((3, 7)), "same": measured})
    assert lk["flat"]["leakage"] == 0.0 and lk["max"] == pytest.approx(lk["same"]["leakage"])
    with pytest.raises(EvaluationError, match="data_spread"):
        dynamic_range(measured, 0.0)


def test_ranking_accuracy_binned_by_gap():
    scores_i = np.array([1.0, 2.0, 0.0, 5.0, 1.0])
    scores_j = np.array([0.0, 3.0, 1.0, 4.0, 1.0])
    labels = np.array([1, 1, 0, 1, -1])
    gaps = np.array([0.1, 0.2, 0.8, 0.9, 0.5])
    out = ranking_accuracy(scores_i, scores_j, labels, gaps, n_bins=2)
    assert out["accuracy"] == 0.75 and out["pairs"] == 4
    assert [b["accuracy"] for b in out["by_gap"]] == [0.5, 1.0]
    assert sum(b["pairs"] for b in out["by_gap"]) == 4


def test_geometric_measures_on_a_box():
    import trimesh

    box = trimesh.creation.box(extents=(0.2, 0.3, 1.5))
    verts = np.asarray(box.vertices)[None]
    assert mesh_volume(verts, box.faces)[0] == pytest.approx(0.09)
    assert mesh_height(verts)[0] == pytest.approx(1.5)
    geo = geometric_measures(verts, box.faces)
    assert geo["volume"][0] == pytest.approx(90.0)  # litres
    assert geo["volume_per_height3"][0] == pytest.approx(0.09 / 1.5**3)
    assert "volume" not in geometric_measures(verts, box.faces, closed=False)


def test_ridge_recovers_a_linear_attribute():
    rng = np.random.default_rng(5)
    basis = rng.normal(size=(3, 20, 3))
    coeffs = rng.uniform(-1, 1, size=(80, 3))
    verts = np.einsum("nc,cvd->nvd", coeffs, basis) + 0.001 * rng.normal(size=(80, 20, 3))
    ridge = RidgeEstimator.fit(verts[:60], coeffs[:60, :2], ["a", "b"])
    pred = ridge.predict(verts[60:])
    assert np.abs(pred - coeffs[60:, :2]).max() < 0.02
    assert ridge.loo_rmse.max() < 0.02
    with pytest.raises(EvaluationError, match="vertices"):
        ridge.predict(verts[:, :10])
