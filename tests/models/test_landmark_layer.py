"""Landmark consistency layer against a slow least-squares solve and exact properties."""

import numpy as np
import pytest
import torch

from rank3dgan.charts.symmetry import orbit
from rank3dgan.models.landmarks import (
    LandmarkConsistency,
    LandmarkStructure,
    solve_scale_translation,
    triplet_landmark_pixels,
)
from rank3dgan.models.projection import SymmetryProjection

N = 8
TRIPLETS = [("a", "b", "c"), ("b", "c", "d"), ("c", "d", "e"), ("d", "e", "a"), ("x", "a", "b")]
K = len(TRIPLETS)


def structure() -> LandmarkStructure:
    return LandmarkStructure(triplet_landmark_pixels(TRIPLETS, N), K, N)


def test_triplet_pixels_follow_the_grid_convention():
    pixels = triplet_landmark_pixels([(7, 8, 9)], 8)
    assert pixels == {7: [(0, 4, 4)], 8: [(0, 0, 0)], 9: [(0, 4, 0), (0, 0, 4)]}


def test_structure_drops_single_chart_landmarks_and_groups_slots():
    s = structure()
    # "x" appears on one chart only; "a".."d" on 3 charts each, "e" on 2.
    assert s.num_landmarks == 5
    assert s.num_slots == 4 * 3 + 2
    assert s.pixel_flat.numel() == s.num_slots + K  # every chart's pi-cone has 2 pixels
    assert int(s.pixels_per_slot.sum()) == s.pixel_flat.numel()
    assert s.pair_a.numel() == 4 * 3 + 1


def consistent_charts(batch: int, seed: int = 0):
    """Charts whose landmark slots are exact images (P - t_k) / s_k of common 3-D points."""
    g = torch.Generator().manual_seed(seed)
    charts = torch.randn(batch, K, 3, N, N, generator=g, dtype=torch.float64)
    points = torch.randn(batch, 5, 3, generator=g, dtype=torch.float64)  # landmarks a..e
    scale = 0.5 + torch.rand(batch, K, generator=g, dtype=torch.float64)
    shift = torch.randn(batch, K, 3, generator=g, dtype=torch.float64)
    s = structure()
    slots = (points[:, s.slot_landmark] - shift[:, s.slot_chart]) / scale[:, s.slot_chart, None]
    return s.scatter(charts, slots), scale, shift


def slow_solve(p: np.ndarray, s: LandmarkStructure, f: int, gamma: float, std: np.ndarray):
    """Row-by-row least squares with s_f = 1, t_f = 0 substituted, for one sample p (S, 3)."""
    unknown = [k for k in range(K) if k != f]
    col = {k: 4 * i for i, k in enumerate(unknown)}  # s_k, then t_k xyz
    rows, rhs = [], []
    chart = s.slot_chart.tolist()
    for a, b in zip(s.pair_a.tolist(), s.pair_b.tolist(), strict=True):
        for c in range(3):
            row, value = np.zeros(4 * (K - 1)), 0.0
            for slot, sign in ((a, 1.0), (b, -1.0)):
                k = chart[slot]
                if k == f:
                    value -= sign * p[slot, c]  # s_f p + t_f moves to the right-hand side
                else:
                    row[col[k]] += sign * p[slot, c]
                    row[col[k] + 1 + c] += sign
            rows.append(row)
            rhs.append(value)
    for k in unknown:
        row = np.zeros(4 * (K - 1))
        row[col[k]] = np.sqrt(gamma)
        rows.append(row)
        rhs.append(np.sqrt(gamma) * std[k] / std[f])
    x = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    scale, shift = np.ones(K), np.zeros((K, 3))
    for k in unknown:
        scale[k], shift[k] = x[col[k]], x[col[k] + 1 : col[k] + 4]
    return scale, shift


@pytest.mark.parametrize("gamma", [0.0, 10.0])
def test_solve_matches_slow_least_squares(gamma):
    torch.manual_seed(0)
    s = structure()
    p = torch.randn(3, s.num_slots, 3, dtype=torch.float64)
    std = 0.5 + torch.rand(K, dtype=torch.float64)
    scale, shift = solve_scale_translation(p, s, 2, gamma, std)
    for b in range(3):
        slow_s, slow_t = slow_solve(p[b].numpy(), s, 2, gamma, std.numpy())
        np.testing.assert_allclose(scale[b].numpy(), slow_s, atol=1e-10)
        np.testing.assert_allclose(shift[b].numpy(), slow_t, atol=1e-10)


def test_consistent_charts_are_left_unchanged_and_scales_recovered():
    charts, scale, shift = consistent_charts(4)
    f = 1
    # prior consistent with the truth: sigma_k proportional to s_k
    layer = LandmarkConsistency(structure(), gamma=10.0).double()
    out, s_fit, t_fit = layer.align(charts, chart_std=3.0 * scale, fixed_chart=f)
    torch.testing.assert_close(out, charts, rtol=0, atol=1e-10)
    torch.testing.assert_close(s_fit, scale / scale[:, f : f + 1], rtol=0, atol=1e-10)
    expected_t = (shift - shift[:, f : f + 1]) / scale[:, f, None, None]
    torch.testing.assert_close(t_fit, expected_t, rtol=0, atol=1e-10)


def aligned_slots(charts, s, scale, shift):
    slots = s.gather(charts)
    return scale[:, s.slot_chart, None] * slots + shift[:, s.slot_chart]


@pytest.mark.parametrize("gamma", [0.0, 10.0])
def test_output_is_consistent_and_only_landmark_pixels_change(gamma):
    torch.manual_seed(0)
    s = structure()
    layer = LandmarkConsistency(s, gamma=gamma)
    charts = torch.randn(3, K, 3, N, N)
    out, scale, shift = layer.align(charts, fixed_chart=0)
    q = aligned_slots(out, s, scale, shift)  # (B, S, 3): must agree within each landmark
    for landmark in range(s.num_landmarks):
        group = q[:, s.slot_landmark == landmark]
        torch.testing.assert_close(group, group[:, :1].expand_as(group), rtol=0, atol=1e-5)
    changed = (out != charts).any(dim=2).reshape(3, -1).any(0)  # (K n n,)
    assert set(changed.nonzero()[:, 0].tolist()) <= set(s.pixel_flat.tolist())
    assert changed.any()


def test_idempotent_without_prior_for_every_fixed_chart():
    """With gamma = 0 a consistent input has an exact fit, so a second pass changes nothing."""
    torch.manual_seed(0)
    layer = LandmarkConsistency(structure(), gamma=0.0).double()
    charts = torch.randn(2, K, 3, N, N, dtype=torch.float64)
    for f in range(K):
        once = layer(charts, fixed_chart=f)
        for g in range(K):
            torch.testing.assert_close(layer(once, fixed_chart=g), once, rtol=0, atol=1e-9)


def test_keeps_symmetric_charts_exactly_symmetric():
    torch.manual_seed(0)
    charts = SymmetryProjection("sphere", "max")(torch.randn(2, K, 3, N, N))
    out = LandmarkConsistency(structure())(charts, fixed_chart=3)
    assert not torch.equal(out, charts)
    for image in orbit(out, "sphere"):
        assert torch.equal(image, out)


def test_gradcheck_through_charts_and_chart_std():
    torch.manual_seed(0)
    layer = LandmarkConsistency(structure(), gamma=10.0).double()
    charts = torch.randn(2, K, 3, N, N, dtype=torch.float64, requires_grad=True)
    std = (0.5 + torch.rand(2, K, dtype=torch.float64)).requires_grad_(True)

    def fn(x, sd):
        return layer(x, sd, fixed_chart=1)

    assert torch.autograd.gradcheck(fn, (charts, std), eps=1e-6, atol=1e-5, fast_mode=True)


def test_switches_on_at_start_epoch_and_random_fixed_chart_in_training():
    layer = LandmarkConsistency(structure(), start_epoch=2)
    charts = torch.randn(2, K, 3, N, N)
    assert not layer.active and layer(charts) is charts
    layer.set_epoch(1)
    assert layer(charts) is charts
    layer.set_epoch(2)
    assert layer.active
    layer.train()
    outs = {tuple(layer(charts)[0, 0, 0, 0, :1].tolist()) for _ in range(20)}
    assert len(outs) > 1  # the fixed chart changes between passes (gamma > 0)
    layer.eval()
    torch.testing.assert_close(layer(charts), layer(charts, fixed_chart=0), rtol=0, atol=0)


def test_chart_std_is_checkpointed_but_indices_are_not():
    layer = LandmarkConsistency(structure(), chart_std=torch.arange(1.0, K + 1))
    state = layer.state_dict()
    assert list(state) == ["chart_std"]
    fresh = LandmarkConsistency(structure())
    fresh.load_state_dict(state)
    assert torch.equal(fresh.chart_std, torch.arange(1.0, K + 1))


def test_bad_structures_raise():
    with pytest.raises(ValueError, match="connected"):
        LandmarkStructure(triplet_landmark_pixels([(1, 2, 3), (4, 5, 6)], N), 2, N)
    with pytest.raises(ValueError, match="connected"):
        LandmarkStructure(triplet_landmark_pixels([(1, 2, 3)], N), 1, N)
    with pytest.raises(ValueError, match="out of range"):
        LandmarkStructure([[(0, 0, 0), (3, 0, 0)]], 2, N)
    with pytest.raises(ValueError, match="two landmarks"):
        LandmarkStructure([[(0, 0, 0), (1, 0, 0)], [(0, 0, 0), (1, 1, 1)]], 2, N)
    with pytest.raises(ValueError, match="chart_std"):
        LandmarkConsistency(structure(), chart_std=torch.ones(K + 1))
    with pytest.raises(ValueError, match="fixed_chart"):
        LandmarkConsistency(structure())(torch.zeros(1, K, 3, N, N), fixed_chart=K)
    with pytest.raises(ValueError, match="even"):
        triplet_landmark_pixels(TRIPLETS, 7)
