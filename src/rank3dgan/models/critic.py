"""Critic D and encoder E (docs/architecture.md; as in the paper's reference code).

Body: 1x1 conv 3K -> w0 -> blocks [conv, conv, avgpool 2x2] -> [3x3 conv at 4x4] x top_convs ->
4x4 valid conv -> feature (B, w_last). LeakyReLU 0.2 after every conv, no normalisation.
The critic puts two linear heads on the shared feature (the paper's auxiliary-classifier design):
a WGAN score and A rank scores. The encoder is the same body with one head of latent_dim + A.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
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
    """Shared convolutional trunk: charts (and log-scales) -> feature (B, w_last).

    Args:
        config: architecture.
    """

    def __init__(self, config: CriticConfig) -> None:
        super().__init__()
        self.config = config
        w = config.widths
        in_channels = 3 * config.num_charts + (config.num_charts if config.global_scale else 0)
        slope = config.negative_slope
        layers: list[nn.Module] = [circular_conv(in_channels, w[0], 1), nn.LeakyReLU(slope)]
        for a, b in zip(w[:-1], w[1:], strict=True):
            for _ in range(config.convs_per_block - 1):
                layers += [circular_conv(a, a), nn.LeakyReLU(slope)]
            layers += [circular_conv(a, b), nn.LeakyReLU(slope), nn.AvgPool2d(2)]
        for _ in range(config.top_convs):
            layers += [circular_conv(w[-1], w[-1]), nn.LeakyReLU(slope)]
        # The only non-periodic layer: 4x4 -> 1x1, a dense layer over the last map.
        layers += [nn.Conv2d(w[-1], w[-1], 4), nn.LeakyReLU(slope), nn.Flatten()]
        self.layers = nn.Sequential(*layers)

    def forward(self, charts: Tensor, log_scale: Tensor | None = None) -> Tensor:
        """Compute the shared feature.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n).
            log_scale: per-chart log-scales, shape (B, K); required iff the config has
                ``global_scale``.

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
        if cfg.global_scale != (log_scale is not None):
            raise ValueError(
                "log_scale must be given exactly when the critic config has global_scale=True"
            )
        if log_scale is not None:
            planes = log_scale[:, :, None, None].expand(-1, -1, n, n)  # (B, K, n, n)
            x = torch.cat((x, planes.to(x.dtype)), dim=1)  # (B, 4K, n, n)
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

    def forward(self, charts: Tensor, log_scale: Tensor | None = None) -> CriticOutput:
        """Score charts.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n).
            log_scale: shape (B, K) when the config has ``global_scale``.

        Returns:
            score (B,) and rank (B, A).
        """
        feature = self.body(charts, log_scale)  # (B, F)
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

    def forward(self, charts: Tensor, log_scale: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Encode charts.

        Args:
            charts: shape (B, K, 3, n, n) or (B, 3K, n, n).
            log_scale: shape (B, K) when the config has ``global_scale``.

        Returns:
            z (B, latent_dim) and r (B, A), unconstrained (r is not clipped to [-1, 1]).
        """
        out = self.head(self.body(charts, log_scale))  # (B, latent_dim + A)
        return out[:, : self.latent_dim], out[:, self.latent_dim :]
