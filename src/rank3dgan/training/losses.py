"""The losses moved to :mod:`rank3dgan.models.losses` (pure tensor functions every trainer,
the baselines included, can import); this module keeps ``rank3dgan.training.losses`` working.
"""

from rank3dgan.models.losses import (
    NOT_COMPARED,
    generator_ranking_loss,
    gradient_penalty,
    ranking_accuracy,
    ranking_loss,
    wgan_critic_loss,
    wgan_generator_loss,
)

__all__ = [
    "NOT_COMPARED",
    "generator_ranking_loss",
    "gradient_penalty",
    "ranking_accuracy",
    "ranking_loss",
    "wgan_critic_loss",
    "wgan_generator_loss",
]
