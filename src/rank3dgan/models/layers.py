"""Periodic building blocks for networks on torus charts (docs/architecture.md).

Every chart is a function on the flat torus, so every spatial operation wraps around: 3x3
convolutions pad circularly, upsampling interpolates across the seam, and the only non-periodic
layer is the critic's final 4x4 valid convolution (it acts as a dense layer on a 4x4 map).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


def circular_conv(in_channels: int, out_channels: int, kernel_size: int = 3) -> nn.Conv2d:
    """A stride-1 convolution that pads circularly, so it is equivariant to torus translations.

    Args:
        in_channels: input channels C_in.
        out_channels: output channels C_out.
        kernel_size: odd kernel size (1 needs no padding).

    Returns:
        ``nn.Conv2d`` mapping (B, C_in, H, W) -> (B, C_out, H, W).
    """
    if kernel_size % 2 != 1:
        raise ValueError(f"circular_conv needs an odd kernel size, got {kernel_size}")
    padding = kernel_size // 2
    return nn.Conv2d(
        in_channels,
        out_channels,
        kernel_size,
        padding=padding,
        padding_mode="circular" if padding else "zeros",
    )


def periodic_upsample2x(x: Tensor) -> Tensor:
    """Bilinear x2 upsampling on the torus: input pixel i lands on output pixel 2i.

    Odd output pixels are the mean of their two neighbours, the last one wrapping around to
    pixel 0. This equals the reference's "pad 1 right/bottom, resize with align_corners to 2s+1,
    crop" and commutes with the chart symmetries (rotations and reflections about pixel 0).

    Args:
        x: feature maps, shape (..., H, W).

    Returns:
        Upsampled maps, shape (..., 2H, 2W).
    """
    x = _upsample_last_axis(x)  # (..., H, 2W)
    return _upsample_last_axis(x.transpose(-1, -2)).transpose(-1, -2)  # (..., 2H, 2W)


def _upsample_last_axis(x: Tensor) -> Tensor:
    """Periodic linear x2 along the last axis: (..., W) -> (..., 2W)."""
    odd = 0.5 * (x + torch.roll(x, shifts=-1, dims=-1))
    return torch.stack((x, odd), dim=-1).flatten(-2)  # (..., W, 2) -> (..., 2W)


class PeriodicUpsample2x(nn.Module):
    """Module form of :func:`periodic_upsample2x`: (..., H, W) -> (..., 2H, 2W)."""

    def forward(self, x: Tensor) -> Tensor:
        return periodic_upsample2x(x)


def reference_init_(module: nn.Module) -> None:
    """Initialise like the reference (tflib): uniform weights with a given std, zero biases.

    Convolutions use std sqrt(4 / (fan_in + fan_out)) with fan = channels * k^2 ("he" init of
    the WGAN-GP code); linear layers use std sqrt(2 / (in + out)) (Glorot). A uniform law with
    std sigma has bound sigma * sqrt(3).

    Args:
        module: every ``nn.Conv2d`` and ``nn.Linear`` inside it is re-initialised in place.
    """
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, nn.Conv2d):
                k2 = layer.kernel_size[0] * layer.kernel_size[1]
                std = math.sqrt(4.0 / ((layer.in_channels + layer.out_channels) * k2))
            elif isinstance(layer, nn.Linear):
                std = math.sqrt(2.0 / (layer.in_features + layer.out_features))
            else:
                continue
            layer.weight.uniform_(-std * math.sqrt(3.0), std * math.sqrt(3.0))
            if layer.bias is not None:
                layer.bias.zero_()


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters (works on the meta device too)."""
    return sum(p.numel() for p in module.parameters())
