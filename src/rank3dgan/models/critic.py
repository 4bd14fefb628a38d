"""Critic D and encoder E (docs/architecture.md; as in the paper's reference code).

Body: 1x1 conv 3K -> w0 -> blocks [conv, conv, avgpool 2x2] -> [3x3 conv at 4x4] x top_convs ->
4x4 valid conv -> feature (B, w_last). LeakyReLU 0.2 after every conv, no normalisation.
The critic puts two linear heads on the shared feature (the paper's auxiliary-classifier design):
a WGAN score and A rank scores. The encoder is the same body with one head of latent_dim + A.
"""

from __future__ import annotations

from typing import NamedTuple

from torch import Tensor, nn

from rank3dgan.models.config import CriticConfig
from rank3dgan.models.layers import circular_conv, reference_init_


class CriticOutput(NamedTuple):
    """What D returns."""

    score: Tensor
    """WGAN critic score, shape (B,)."""
    rank: Tensor
    """Rank scores, one per attribute, shape (B, A)."""


class CriticBody(nn.Module):
    """Shared convolutional trunk: charts -> feature (B, w_last).

    Args:
        config: architecture.
    """

    def __init__(self, config: CriticConfig) -> None:
        super().__init__()
        self.config = config
        w = config.widths
        slope = config.negative_slope
        layers: list[nn.Module] = [circular_conv(3 * config.num_charts, w[0], 1)]
        layers.append(nn.LeakyReLU(slope))
        for a, b in zip(w[:-1], w[1:], strict=True):
            for _ in range(config.convs_per_block - 1):
                layers += [circular_conv(a, a), nn.LeakyReLU(slope)]
            layers += [circular_conv(a, b), nn.LeakyReLU(slope), nn.AvgPool2d(2)]
        for _ in range(config.top_convs):
            layers += [circular_conv(w[-1], w[-1]), nn.LeakyReLU(slope)]
        # The only non-periodic layer: 4x4 -> 1x1, a dense layer over the last map.
        layers += [nn.Conv2d(w[-1], w[-1], 4), nn.LeakyReLU(slope), nn.Flatten()]
        self.layers = nn.Sequential(*layers)

    def forward(self, charts: Tensor) -> Tensor:
        """Compute the shared feature.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n).

        Returns:
            Feature, shape (B, w_last).
        """
        cfg = self.config
        n = cfg.chart_size
        x = charts.reshape(charts.shape[0], -1, *charts.shape[-2:])  # (B, 3K, n, n)
        if x.shape[1:] != (3 * cfg.num_charts, n, n):
            raise ValueError(
                f"expected charts (B, {cfg.num_charts}, 3, {n}, {n}) or "
                f"(B, {3 * cfg.num_charts}, {n}, {n}), got {tuple(charts.shape)}"
            )
        return self.layers(x)


class Critic(nn.Module):
    """WGAN critic with a ranking head on the shared feature.

    Args:
        config: architecture.
    """

    def __init__(self, config: CriticConfig) -> None:
        super().__init__()
        self.config = config
        self.body = CriticBody(config)
        self.score_head = nn.Linear(config.feature_dim, 1)
        self.rank_head = nn.Linear(config.feature_dim, config.num_attributes)
        reference_init_(self)

    def forward(self, charts: Tensor) -> CriticOutput:
        """Score charts.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n).

        Returns:
            score (B,) and rank (B, A).
        """
        feature = self.body(charts)  # (B, F)
        return CriticOutput(self.score_head(feature)[:, 0], self.rank_head(feature))


class Encoder(nn.Module):
    """E(x) -> (z, r): the critic's architecture with a latent_dim + A output.

    Args:
        config: the critic architecture to reuse.
        latent_dim: dimension of z.
    """

    def __init__(self, config: CriticConfig, latent_dim: int = 128) -> None:
        super().__init__()
        self.config = config
        self.latent_dim = latent_dim
        self.body = CriticBody(config)
        self.head = nn.Linear(config.feature_dim, latent_dim + config.num_attributes)
        reference_init_(self)

    def forward(self, charts: Tensor) -> tuple[Tensor, Tensor]:
        """Encode charts.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n).

        Returns:
            z (B, latent_dim) and r (B, A), unconstrained (r is not clipped to [-1, 1]).
        """
        out = self.head(self.body(charts))  # (B, latent_dim + A)
        return out[:, : self.latent_dim], out[:, self.latent_dim :]
