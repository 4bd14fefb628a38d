"""Generator G(z, r) of Rank3DGAN (docs/architecture.md; as in the paper's reference code).

Linear(latent + A -> 4*4*w0) -> w0 x 4 x 4 -> [3x3 conv] x base_convs -> blocks
[up x2, conv, conv] -> 1x1 conv to 3K -> projection -> landmark consistency.
ReLU everywhere, no normalisation layers, every 3x3 conv circular.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from rank3dgan.models.config import GeneratorConfig
from rank3dgan.models.landmarks import LandmarkConsistency, LandmarkStructure
from rank3dgan.models.layers import PeriodicUpsample2x, circular_conv, reference_init_
from rank3dgan.models.projection import SymmetryProjection


class GeneratorOutput(NamedTuple):
    """What G returns."""

    charts: Tensor
    """Generated charts, shape (B, K, 3, n, n): invariant and landmark-consistent."""
    verts: Tensor | None = None
    """The mesh itself, shape (B, V, 3) in metres, when G makes one (basis output); else None
    (the mesh comes from the charts through the lift)."""
    coefficients: Tensor | None = None
    """The whitened basis coefficients (B, K) the mesh is made of (basis output); else None."""


def checked_inputs(config: GeneratorConfig, z: Tensor, r: Tensor | None) -> Tensor:
    """r of G(z, r), checked against z (B, latent_dim): (B, A), zeros (B, 0) for None."""
    if r is None:
        r = z.new_zeros(z.shape[0], 0)
    if z.shape[-1] != config.latent_dim or r.shape[-1] != config.num_attributes:
        raise ValueError(
            f"expected z (B, {config.latent_dim}) and r (B, {config.num_attributes}), got "
            f"{tuple(z.shape)} and {tuple(r.shape)}"
        )
    return r


def _conv_relu(in_channels: int, out_channels: int) -> list[nn.Module]:
    return [circular_conv(in_channels, out_channels), nn.ReLU()]


class Generator(nn.Module):
    """Multi-chart generator.

    Args:
        config: architecture.
        structure: landmark structure of the K charts; required unless
            ``config.landmark_start_epoch`` is None.
        chart_std: data per-chart std sigma_k, shape (K,), for the landmark layer's scale prior;
            ones when None.
        chart_offset: what to add to the output charts, shape (K, 3, n, n), so that they are
            a per-chart affine image of the mesh, which the landmark layer assumes: the
            normalised mean chart under residual normalisation (G makes deviations from it);
            None (zero) when G makes charts that are affine images already.
    """

    def __init__(
        self,
        config: GeneratorConfig,
        structure: LandmarkStructure | None = None,
        chart_std: Tensor | None = None,
        chart_offset: Tensor | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        w = config.widths
        self.input_dim = config.latent_dim + config.num_attributes
        self.linear = nn.Linear(self.input_dim, 16 * w[0])
        base: list[nn.Module] = []
        for _ in range(config.base_convs):
            base += _conv_relu(w[0], w[0])
        self.base = nn.Sequential(*base)
        blocks = []
        for a, b in zip(w[:-1], w[1:], strict=True):
            layers: list[nn.Module] = [PeriodicUpsample2x(), *_conv_relu(a, b)]
            for _ in range(config.convs_per_block - 1):
                layers += _conv_relu(b, b)
            blocks.append(nn.Sequential(*layers))
        self.blocks = nn.Sequential(*blocks)
        self.to_charts = circular_conv(w[-1], 3 * config.num_charts, kernel_size=1)
        self.projection = SymmetryProjection(config.chart_kind, config.projection)
        self.landmarks: LandmarkConsistency | None = None
        if config.landmark_start_epoch is not None:
            if structure is None:
                raise ValueError(
                    "the generator's landmark layer needs a LandmarkStructure; pass one or set "
                    "landmark_start_epoch=None"
                )
            if structure.num_charts != config.num_charts:
                raise ValueError(
                    f"structure has {structure.num_charts} charts, config {config.num_charts}"
                )
            self.landmarks = LandmarkConsistency(
                structure, config.landmark_gamma, chart_std, config.landmark_start_epoch
            )
        if chart_offset is not None:
            n = config.chart_size
            if tuple(chart_offset.shape) != (config.num_charts, 3, n, n):
                raise ValueError(
                    f"chart_offset must have shape ({config.num_charts}, 3, {n}, {n}), got "
                    f"{tuple(chart_offset.shape)}"
                )
            chart_offset = chart_offset.detach().float()
        # Rebuilt from the normalisation statistics with the network, so not in the state dict.
        self.register_buffer("chart_offset", chart_offset, persistent=False)
        reference_init_(self)

    def set_epoch(self, epoch: int) -> None:
        """Tell the generator the current (0-based) epoch; switches the landmark layer."""
        if self.landmarks is not None:
            self.landmarks.set_epoch(epoch)

    def forward(self, z: Tensor, r: Tensor | None = None) -> GeneratorOutput:
        """Generate charts.

        Args:
            z: latent codes, shape (B, latent_dim).
            r: attribute values in [-1, 1], shape (B, A); may be None when A = 0.

        Returns:
            charts (B, K, 3, n, n) (no mesh: ``verts`` and ``coefficients`` are None).
        """
        cfg = self.config
        r = checked_inputs(cfg, z, r)
        h = torch.relu(self.linear(torch.cat((z, r), dim=1)))  # (B, 16 w0)
        h = self.base(h.reshape(-1, cfg.widths[0], 4, 4))  # (B, w0, 4, 4)
        h = self.blocks(h)  # (B, w_last, n, n)
        n = cfg.chart_size
        charts = self.to_charts(h).reshape(-1, cfg.num_charts, 3, n, n)  # (B, K, 3, n, n)
        charts = self.projection(charts)
        if self.landmarks is not None:
            if self.chart_offset is None:
                charts = self.landmarks(charts)
            else:
                charts = self.landmarks(charts + self.chart_offset) - self.chart_offset
        return GeneratorOutput(charts)
