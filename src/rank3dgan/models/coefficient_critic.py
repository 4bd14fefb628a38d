"""A second, cheap critic on the basis generator's coefficients.

The chart critic (:class:`rank3dgan.models.critic.Critic`) is the paper's and gives clean
control, but it costs about a second a step on one CPU thread and, alone, drops modes (COV 0.35,
1-NNA 0.80 on anny-body-lite). An MLP critic on the K whitened PCA coefficients of the same
meshes costs milliseconds a step, so it can take several steps per generator step; in a trial it
brought 1-NNA to 0.55-0.58 in two minutes. It sees the real meshes' coefficients
(``LinearBasis.coefficients``, exact in the basis's span) and G's own.

Minibatch standard deviation (Karras et al. 2018, ProGAN §3) appends, to each sample's feature,
the batch's mean per-feature std, so the critic can tell a collapsed batch from a diverse one.
It is computed over the batch passed in, so real and generated batches must go through
separate calls (the training loop does this).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from rank3dgan.models.critic import CriticOutput


def minibatch_std(feature: Tensor) -> Tensor:
    """Mean over features of the per-feature std over the batch, one value per sample.

    Args:
        feature: shape (B, F), B >= 2.

    Returns:
        Shape (B, 1): the same value in every row.
    """
    if feature.shape[0] < 2:
        raise ValueError(f"minibatch std needs a batch of at least 2, got {feature.shape[0]}")
    std = (feature.var(dim=0, unbiased=False) + 1e-8).sqrt().mean()
    return std.expand(feature.shape[0], 1)


class CoefficientCritic(nn.Module):
    """D_c(c) -> WGAN score (B,) and A rank scores, an MLP on whitened basis coefficients.

    LeakyReLU 0.2 MLP trunk; the WGAN head reads the trunk's feature (and, with
    ``minibatch_std``, the batch's std of that feature); the rank head reads the feature only,
    so a sample's rank score does not depend on the batch it came with.

    Args:
        basis_size: K, coefficients per mesh.
        num_attributes: A, rank scores.
        widths: hidden widths of the trunk.
        minibatch_std: append the batch std feature before the WGAN head.
        input_scale: (K,) multiplies the coefficients before the trunk (None: ones). With the
            basis's stds, normalised to unit RMS, the critic sees metric coefficients, so a
            direction weighs what it moves the mesh, not one unit each as when whitened.
    """

    def __init__(
        self,
        basis_size: int,
        num_attributes: int,
        widths: tuple[int, ...] = (256, 256),
        minibatch_std: bool = False,
        input_scale: Tensor | None = None,
    ) -> None:
        super().__init__()
        if basis_size < 1 or not widths or min(widths) < 1:
            raise ValueError(
                f"need basis_size >= 1 and positive widths, got {basis_size}, {widths}"
            )
        layers: list[nn.Module] = []
        width = basis_size
        for w in widths:
            layers += [nn.Linear(width, w), nn.LeakyReLU(0.2)]
            width = w
        self.trunk = nn.Sequential(*layers)
        self.use_minibatch_std = minibatch_std
        self.score_head = nn.Linear(width + int(minibatch_std), 1)
        self.rank_head = nn.Linear(width, num_attributes)
        self.basis_size = basis_size
        scale = torch.ones(basis_size) if input_scale is None else input_scale.float().flatten()
        if scale.shape != (basis_size,):
            raise ValueError(f"input_scale must have {basis_size} entries, got {scale.shape}")
        self.register_buffer("input_scale", scale.clone())

    def forward(self, coefficients: Tensor) -> CriticOutput:
        """Score coefficients.

        Args:
            coefficients: (B, K) whitened coefficients of one group (all real or all
                generated) when ``minibatch_std`` is on.

        Returns:
            score (B,) and rank (B, A).
        """
        if coefficients.dim() != 2 or coefficients.shape[1] != self.basis_size:
            raise ValueError(
                f"expected coefficients (B, {self.basis_size}), got {tuple(coefficients.shape)}"
            )
        feature = self.trunk(coefficients * self.input_scale)  # (B, F)
        head_in = feature
        if self.use_minibatch_std:
            head_in = torch.cat((feature, minibatch_std(feature)), dim=1)  # (B, F + 1)
        return CriticOutput(self.score_head(head_in)[:, 0], self.rank_head(feature))
