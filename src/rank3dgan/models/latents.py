"""The one recipe every generator's codes are drawn by, so a seed means the same z everywhere
(latents.json records it as ``Z_RECIPE``)."""

from __future__ import annotations

import torch
from torch import Tensor


def draw_latents(
    count: int, latent_dim: int, seed: int | None = None, device: str | torch.device = "cpu"
) -> Tensor:
    """``count`` codes z ~ N(0, I), shape (count, latent_dim), drawn on the CPU from
    ``torch.Generator().manual_seed(seed)`` (the global generator when seed is None), then
    moved to ``device``."""
    g = torch.Generator().manual_seed(seed) if seed is not None else None
    return torch.randn(count, latent_dim, generator=g).to(device)
