"""A non-linear decoder of the basis coefficients, trained first on the real meshes.

A linear basis spans the data, but a generator that moves straight through it bends a raised
arm: a rotation is not linear in vertex positions, so the blend between two real poses shortens
the arm and leaves the data. A small autoencoder on the K whitened PCA coefficients, with a
code of D << K dimensions, learns the curved sheet the real meshes lie on; G then emits a code
and the frozen decoder maps it onto that sheet (``generator_output=decoder:D``), so every
sample is a mesh the decoder can make, and the GAN only has to learn the distribution and the
path of r over D numbers.

The reconstruction loss is per-vertex: the basis directions are orthonormal, so
``||B diag(std) (c' - c)||^2 = ||std * (c' - c)||^2`` is the squared vertex error summed over
the mesh, and the loss weighs each coefficient by what it moves the mesh. Codes are
standardised after training (zero mean, unit std over the training meshes), so N(0, I) in code
space covers the data's codes and ``latent_skip`` can start G there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn


def _mlp(sizes: tuple[int, ...]) -> nn.Sequential:
    """Linear layers between ``sizes`` with SiLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.SiLU())
    return nn.Sequential(*layers)


class CoefficientAutoencoder(nn.Module):
    """Whitened coefficients (B, K) <-> standardised codes (B, D).

    Both maps are a linear layer plus an MLP (SiLU, ``widths``). They start as PCA at size D
    (the linear parts keep the leading D coefficients, the MLPs output zero); training bends
    that answer.

    Args:
        basis_size: K.
        code_size: D.
        widths: hidden widths of each MLP (the decoder uses them reversed).
    """

    def __init__(self, basis_size: int, code_size: int, widths: tuple[int, ...] = (256, 256)):
        super().__init__()
        if not 1 <= code_size <= basis_size:
            raise ValueError(f"code size must be in [1, {basis_size}], got {code_size}")
        self.basis_size, self.code_size = basis_size, code_size
        self.enc_linear = nn.Linear(basis_size, code_size)
        self.enc_mlp = _mlp((basis_size, *widths, code_size))
        self.dec_linear = nn.Linear(code_size, basis_size)
        self.dec_mlp = _mlp((code_size, *reversed(widths), basis_size))
        # Start as PCA at size D: the linear maps keep the leading D whitened coefficients and
        # the MLPs' last layers are zero, so training only bends an exact linear answer.
        with torch.no_grad():
            eye = torch.eye(code_size, basis_size)
            self.enc_linear.weight.copy_(eye)
            self.dec_linear.weight.copy_(eye.T)
            for lin in (self.enc_linear, self.dec_linear):
                lin.bias.zero_()
            for mlp in (self.enc_mlp, self.dec_mlp):
                mlp[-1].weight.zero_()
                mlp[-1].bias.zero_()
        # Code statistics over the training meshes (set by fit_autoencoder).
        self.register_buffer("code_mean", torch.zeros(code_size))
        self.register_buffer("code_std", torch.ones(code_size))

    def encode(self, coefficients: Tensor) -> Tensor:
        """(B, K) whitened coefficients -> (B, D) standardised codes."""
        raw = self.enc_linear(coefficients) + self.enc_mlp(coefficients)
        return (raw - self.code_mean) / self.code_std

    def decode(self, code: Tensor) -> Tensor:
        """(B, D) standardised codes -> (B, K) whitened coefficients."""
        raw = code * self.code_std + self.code_mean
        return self.dec_linear(raw) + self.dec_mlp(raw)

    def forward(self, coefficients: Tensor) -> Tensor:
        """Reconstruction (B, K) -> (B, K)."""
        return self.decode(self.encode(coefficients))


@dataclass(frozen=True)
class AutoencoderFit:
    """What :func:`fit_autoencoder` measured (per-vertex errors in millimetres)."""

    train_mm: float
    """Mean per-vertex reconstruction error on the training meshes."""
    holdout_mm: float | None
    """The same on held-out meshes (None: none given)."""
    pca_holdout_mm: float | None
    """PCA truncated to D directions on the same held-out meshes: the linear bound the
    decoder is compared with."""
    steps: int
    """Adam steps taken."""


def vertex_error_mm(coefficients: Tensor, target: Tensor, std: Tensor, vertices: int) -> Tensor:
    """Root-mean-square per-vertex error of each mesh, (B,) millimetres.

    Args:
        coefficients: (B, K) whitened coefficients.
        target: (B, K).
        std: (K,) the basis's stds in metres.
        vertices: V, to turn the summed squared error into a per-vertex one.
    """
    sq = (((coefficients - target) * std) ** 2).sum(-1) / vertices
    return 1000.0 * sq.sqrt()


def fit_autoencoder(
    train: Tensor,
    std: Tensor,
    vertices: int,
    code_size: int,
    widths: tuple[int, ...] = (256, 256),
    steps: int = 3000,
    holdout: Tensor | None = None,
    seed: int = 0,
    batch_size: int = 256,
    lr: float = 1e-3,
) -> tuple[CoefficientAutoencoder, AutoencoderFit]:
    """Train the autoencoder on real meshes' coefficients and standardise its codes.

    Args:
        train: (N, K) whitened coefficients of the training meshes.
        std: (K,) the basis's stds in metres (the per-vertex weighting).
        vertices: V.
        code_size: D.
        widths: hidden widths.
        steps: Adam steps (cosine-decayed learning rate).
        holdout: (M, K) held-out coefficients to report on, or None.
        seed: initial weights and batches.
        batch_size: meshes per step.
        lr: initial learning rate.

    Returns:
        The trained network (eval mode, no gradients) and its measurements.
    """
    device = train.device
    torch.manual_seed(seed)
    ae = CoefficientAutoencoder(train.shape[1], code_size, widths).to(device)
    weight = (std / std.norm()).to(device) * math.sqrt(train.shape[1])  # metric, unit RMS
    opt = torch.optim.Adam(ae.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        idx = torch.randint(len(train), (min(batch_size, len(train)),), generator=gen)
        x = train[idx.to(device)]
        loss = (((ae(x) - x) * weight) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    ae.eval().requires_grad_(False)
    with torch.no_grad():
        raw = ae.enc_linear(train) + ae.enc_mlp(train)
        ae.code_mean.copy_(raw.mean(0))
        ae.code_std.copy_(raw.std(0).clamp_min(1e-6))
        std = std.to(device)
        train_mm = float(vertex_error_mm(ae(train), train, std, vertices).mean())
        holdout_mm = pca_mm = None
        if holdout is not None and len(holdout):
            holdout_mm = float(vertex_error_mm(ae(holdout), holdout, std, vertices).mean())
            truncated = torch.cat(
                (
                    holdout[:, :code_size],
                    holdout.new_zeros(len(holdout), holdout.shape[1] - code_size),
                ),
                dim=1,
            )
            pca_mm = float(vertex_error_mm(truncated, holdout, std, vertices).mean())
    return ae, AutoencoderFit(train_mm, holdout_mm, pca_mm, steps)
