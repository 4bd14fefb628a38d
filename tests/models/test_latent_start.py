"""G's latent start: the fast maps against slow, obviously-correct versions, and fits that
reproduce the distribution they were fitted to."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rank3dgan.models.config import GeneratorConfig
from rank3dgan.models.latent_start import (
    MARGINAL_LEVELS,
    LatentStart,
    marginal_map,
    parse_start,
)


def _phi(x: float) -> float:
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def test_marginal_map_is_the_quantile_function_between_levels():
    torch.manual_seed(0)
    quantiles = torch.sort(torch.randn(9, 3) * 2, dim=0).values  # (L, m), increasing columns
    z = torch.randn(20, 3) * 1.5
    fast = marginal_map(z, quantiles)
    levels = np.linspace(0, 1, 9)
    for b in range(20):
        for k in range(3):
            slow = np.interp(_phi(float(z[b, k])), levels, quantiles[:, k].numpy())
            assert abs(float(fast[b, k]) - slow) < 1e-5
    # Monotone in z and inside the quantiles' range, however far z goes.
    far = marginal_map(torch.tensor([[-40.0, 0.0, 40.0]]), quantiles)
    assert float(far[0, 0]) >= float(quantiles[0, 0]) - 1e-6
    assert float(far[0, 2]) <= float(quantiles[-1, 2]) + 1e-6
    z.requires_grad_(True)
    marginal_map(z, quantiles).sum().backward()
    assert bool((z.grad >= 0).all()) and float(z.grad.abs().sum()) > 0


def test_marginals_fit_reproduces_a_skewed_bounded_distribution():
    gen = torch.Generator().manual_seed(2)
    values = torch.cat(
        (
            torch.rand(4000, 1, generator=gen) * 3 - 1,  # uniform on [-1, 2]
            torch.randn(4000, 1, generator=gen).exp(),
        ),
        dim=1,
    )  # log-normal
    start = LatentStart("marginals", 2).fit(values)
    out = start(torch.randn(20000, 3, generator=gen))
    for k in range(2):
        for q in (0.05, 0.25, 0.5, 0.75, 0.95):
            real_q = float(torch.quantile(values[:, k], q))
            assert abs(float(torch.quantile(out[:, k], q)) - real_q) < 0.05 * (1 + abs(real_q))
    assert float(out[:, 0].min()) >= float(values[:, 0].min()) - 1e-6  # never past the data
    assert float(out[:, 0].max()) <= float(values[:, 0].max()) + 1e-6


def test_conditional_mixture_draws_the_cluster_and_the_line_the_score_asks_for():
    """Planted: a two-humped score picks one of two clusters of the first coefficient (-3 or
    +3) and moves the second along 2 s. Drawn at the low / high end of r, every draw is in
    the low / high cluster with the cluster's spread and the second coefficient sits at
    2 S(u); over uniform r the clusters come back with their weights and nothing between."""
    gen = torch.Generator().manual_seed(5)
    n = 4000
    high = torch.rand(n, generator=gen) > 0.5
    hump = torch.rand(n, generator=gen) * 0.3 + 0.7 * high
    s = ((hump - hump.mean()) / hump.std())[:, None]  # (n, 1)
    noise = torch.randn(n, 2, generator=gen) * 0.1
    c = torch.stack((torch.where(high, 3.0, -3.0), 2 * s[:, 0]), 1) + noise
    start = LatentStart("conditional:2", 2, attributes=1).fit(c, scores=s)
    grid = np.linspace(0, 1, MARGINAL_LEVELS)
    for r, cluster in ((-1.0, -3.0), (-0.2, -3.0), (0.2, 3.0), (1.0, 3.0)):
        out = start(torch.randn(3000, 3, generator=gen), torch.full((3000, 1), r))
        assert float((out[:, 0] - cluster).abs().max()) < 0.6
        assert abs(float(out[:, 0].std()) - 0.1) < 0.01
        u = min(max((r + 1) / 2, 0.02), 0.98)
        level = np.interp(u, grid, np.quantile(s[:, 0].numpy(), grid, method="nearest"))
        assert abs(float(out[:, 1].mean()) - 2 * level) < 0.03
    # At r = 0 (the median) the start is at a real mesh's score, not in the gap between the
    # humps (which the interpolated median is), and every draw is in a cluster.
    median = float(start.scores_at(torch.zeros(1, 1), 1)[0, 0])
    assert float((s[:, 0] - median).abs().min()) < 1e-5
    gap = (float(s[~high, 0].max()), float(s[high, 0].min()))
    assert not gap[0] < median < gap[1], (median, gap)
    out = start(torch.randn(3000, 3, generator=gen), torch.zeros(3000, 1))
    assert float((out[:, 0].abs() < 2).float().mean()) == 0.0
    out = start(torch.randn(6000, 3, generator=gen), torch.rand(6000, 1, generator=gen) * 2 - 1)
    # The clusters' own weights (0.476 high here; the clip at 2% / 98% is symmetric).
    assert abs(float((out[:, 0] > 0).float().mean()) - float(high.float().mean())) < 0.02
    assert float((out[:, 0].abs() < 2).float().mean()) < 0.001


def test_unfitted_start_loads_a_fitted_one_from_its_state_dict():
    values = torch.randn(100, 4) * 3 + 1
    fitted = LatentStart("conditional:3", 4, 1).fit(values, scores=values[:, :1])
    fresh = LatentStart("conditional:3", 4, 1)
    fresh.load_state_dict(fitted.state_dict())
    z, r = torch.randn(16, 5), torch.rand(16, 1) * 2 - 1
    torch.testing.assert_close(fresh(z, r), fitted(z, r))
    assert LatentStart("gaussian", 4).state_dict() == {}  # old checkpoints load unchanged


@pytest.mark.parametrize(
    "text, message",
    [
        ("normal", "gaussian, marginals or conditional:N"),
        ("mixture:2", "gaussian, marginals or conditional:N"),
        ("conditional", "gaussian, marginals or conditional:N"),
        ("conditional:0", "N >= 1"),
        ("conditional:x", "N >= 1"),
        ("marginals:3", "gaussian, marginals or conditional:N"),
    ],
)
def test_bad_start_names_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        parse_start(text)


def test_config_refuses_a_start_it_cannot_serve():
    base = dict(num_charts=1, chart_size=16, widths=(16, 8, 4), output="basis", basis_size=8)
    with pytest.raises(ValueError, match="needs latent_skip"):
        GeneratorConfig(**base, latent_start="marginals")
    with pytest.raises(ValueError, match="selector"):
        GeneratorConfig(**base, latent_dim=8, latent_skip=True, latent_start="conditional:2")
    GeneratorConfig(**base, latent_dim=9, latent_skip=True, latent_start="conditional:2")
    with pytest.raises(ValueError, match="too few|at least"):
        LatentStart("conditional:10", 2).fit(torch.randn(5, 2))
