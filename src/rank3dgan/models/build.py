"""One call that builds G, D and E from a ModelConfig."""

from __future__ import annotations

from typing import NamedTuple

from torch import Tensor

from rank3dgan.models.config import ModelConfig
from rank3dgan.models.critic import Critic, Encoder
from rank3dgan.models.generator import Generator
from rank3dgan.models.landmarks import LandmarkStructure


class Models(NamedTuple):
    """The three networks of one Rank3DGAN model."""

    generator: Generator
    """G(z, r) -> charts (B, K, 3, n, n)."""
    critic: Critic
    """D(charts) -> score (B,), rank (B, A)."""
    encoder: Encoder
    """E(charts) -> z (B, latent_dim), r (B, A)."""


def build_models(
    config: ModelConfig,
    structure: LandmarkStructure | None = None,
    chart_std: Tensor | None = None,
) -> Models:
    """Construct G, D and E (on the current default device; use ``torch.device("meta")`` to
    count parameters without allocating).

    Args:
        config: the model configuration.
        structure: landmark structure, needed when the generator has a landmark layer.
        chart_std: data per-chart std sigma_k, shape (K,), for the landmark layer's prior.

    Returns:
        The generator, critic and encoder.
    """
    return Models(
        Generator(config.generator, structure, chart_std),
        Critic(config.critic),
        Encoder(config.critic, config.generator.latent_dim),
    )
