"""The critic's rank head learns to order a separable toy set (issue 4)."""

import torch

from rank3dgan.models import Critic, CriticConfig
from rank3dgan.models.losses import ranking_accuracy, ranking_loss

TINY_CRITIC = CriticConfig(
    num_charts=3, chart_size=8, num_attributes=2, widths=(8, 16), convs_per_block=1
)
"""A critic of 3 charts at 8^2 and two attributes: a few thousand parameters."""


def toy_charts(attribute: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Charts (P, 3, 3, 8, 8): a fixed smooth pattern scaled by the attribute, plus noise."""
    grid = torch.linspace(0, 2 * torch.pi, 9)[:-1]
    pattern = torch.cos(grid)[:, None] * torch.sin(grid)[None, :]  # (8, 8)
    noise = 0.3 * torch.randn(attribute.shape[0], 3, 3, 8, 8, generator=generator)
    return (1.0 + attribute)[:, None, None, None, None] * pattern + noise


def test_rank_head_orders_a_separable_toy_set():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    cfg = TINY_CRITIC
    critic = Critic(cfg)
    optimiser = torch.optim.Adam(critic.parameters(), lr=1e-3, betas=(0.5, 0.9))
    for _ in range(200):
        a_i, a_j = torch.rand(2, 32, generator=g).unbind(0)
        labels = (a_i > a_j).long()[:, None].expand(-1, cfg.num_attributes)
        out = critic(torch.cat((toy_charts(a_i, g), toy_charts(a_j, g))))
        rank_i, rank_j = out.rank.chunk(2)
        loss = ranking_loss(rank_i, rank_j, labels)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        a_i, a_j = torch.rand(2, 500, generator=g).unbind(0)
        labels = (a_i > a_j).long()[:, None].expand(-1, cfg.num_attributes)
        rank_i, rank_j = critic(torch.cat((toy_charts(a_i, g), toy_charts(a_j, g)))).rank.chunk(2)
        accuracy = ranking_accuracy(rank_i, rank_j, labels)
    assert (accuracy > 0.95).all(), accuracy
