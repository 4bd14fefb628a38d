"""Rank3DGAN losses as pure functions (paper §3; docs/architecture.md).

L_D = mean D(G(z, r)) - mean D(x) + lambda GP + L_rank(real pairs)
L_G = -mean D(G(z, r)) + nu L_rank(G pairs, 1[r1 > r2])

Beside WGAN-GP, the non-saturating logistic loss with an R1 penalty (Mescheder et al. 2018) is
here for an ablation (``TrainConfig.adversarial_loss``).

The rank loss is the logistic loss on score differences; with several attributes it is summed
over attributes (paper eq. m-rank), each attribute averaged over the pairs compared on it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor
from torch.nn import functional as F

NOT_COMPARED = -1
"""Pair label meaning "this attribute was not compared on this pair"."""


def wgan_critic_loss(real_scores: Tensor, fake_scores: Tensor) -> Tensor:
    """Wasserstein critic loss mean D(fake) - mean D(real).

    Args:
        real_scores: D(x), shape (B,).
        fake_scores: D(G(z, r)), shape (B',).

    Returns:
        Scalar loss.
    """
    return fake_scores.mean() - real_scores.mean()


def wgan_generator_loss(fake_scores: Tensor) -> Tensor:
    """Wasserstein generator loss -mean D(G(z, r)).

    Args:
        fake_scores: shape (B,).

    Returns:
        Scalar loss.
    """
    return -fake_scores.mean()


def nonsaturating_critic_loss(real_scores: Tensor, fake_scores: Tensor) -> Tensor:
    """Logistic critic loss mean softplus(-D(x)) + mean softplus(D(G(z, r))) (Goodfellow et al.).

    Args:
        real_scores: D(x), shape (B,).
        fake_scores: D(G(z, r)), shape (B',).

    Returns:
        Scalar loss.
    """
    return F.softplus(-real_scores).mean() + F.softplus(fake_scores).mean()


def nonsaturating_generator_loss(fake_scores: Tensor) -> Tensor:
    """Non-saturating generator loss mean softplus(-D(G(z, r))) = -mean log sigmoid(D(G)).

    Args:
        fake_scores: shape (B,).

    Returns:
        Scalar loss.
    """
    return F.softplus(-fake_scores).mean()


def r1_penalty(
    critic: Callable[..., Tensor], real: Tensor | Sequence[Tensor], weight: float
) -> Tensor:
    """R1 penalty weight / 2 * mean_b ||grad_x D(x_b)||^2 at the real inputs (Mescheder et al.).

    Args:
        critic: maps the inputs (positional) to scores (B,) or (B, 1).
        real: real inputs, each (B, ...); a single tensor or a sequence.
        weight: gamma.

    Returns:
        Scalar penalty, already multiplied by ``weight / 2``.
    """
    reals = (real,) if isinstance(real, Tensor) else tuple(real)
    at_real = torch.zeros(reals[0].shape[0], device=reals[0].device, dtype=reals[0].dtype)
    return gradient_penalty(critic, reals, reals, weight / 2, alpha=at_real, target=0.0)


def gradient_penalty(
    critic: Callable[..., Tensor],
    real: Tensor | Sequence[Tensor],
    fake: Tensor | Sequence[Tensor],
    weight: float = 10.0,
    alpha: Tensor | None = None,
    target: float = 1.0,
) -> Tensor:
    """WGAN-GP penalty weight * mean_b (||grad_x D(x_hat_b)|| - target)^2 (Gulrajani et al.).

    x_hat = x + alpha (G - x) with one alpha ~ U(0, 1) per sample. Inputs are detached, and
    the graph is kept (``create_graph``), so the penalty trains every critic parameter the
    score depends on: with a rank head sharing the body, the body gets the penalty's gradient
    and the rank head gets none (pass a function that returns only the WGAN score).

    Args:
        critic: maps the interpolated inputs (positional, in the order given) to scores (B,)
            or (B, 1), e.g. ``lambda x: D(x).score``.
        real: real inputs, each of shape (B, ...), e.g. charts (B, K, 3, n, n); a single
            tensor or a sequence.
        fake: generated inputs, same structure and shapes as ``real``.
        weight: lambda (reference 10).
        alpha: interpolation weights, shape (B,); drawn uniformly when None.
        target: the gradient norm aimed at: 1 for the WGAN critic, 0 for R1's penalty at the
            real inputs (:func:`r1_penalty`).

    Returns:
        Scalar penalty, already multiplied by ``weight``.
    """
    reals = (real,) if isinstance(real, Tensor) else tuple(real)
    fakes = (fake,) if isinstance(fake, Tensor) else tuple(fake)
    if len(reals) != len(fakes):
        raise ValueError(f"real has {len(reals)} inputs and fake {len(fakes)}")
    batch = reals[0].shape[0]
    if alpha is None:
        alpha = torch.rand(batch, device=reals[0].device, dtype=reals[0].dtype)
    mixed = []
    for x, g in zip(reals, fakes, strict=True):
        a = alpha.reshape(batch, *([1] * (x.dim() - 1))).to(x.dtype)
        mixed.append((x.detach() + a * (g.detach() - x.detach())).requires_grad_(True))
    scores = critic(*mixed).reshape(batch)
    grads = torch.autograd.grad(scores.sum(), mixed, create_graph=True)
    flat = torch.cat([g.reshape(batch, -1) for g in grads], dim=1)  # (B, total input size)
    norms = torch.linalg.vector_norm(flat, dim=1)  # (B,)
    return weight * ((norms - target) ** 2).mean()


def ranking_loss(scores_i: Tensor, scores_j: Tensor, labels: Tensor) -> Tensor:
    """Logistic (RankNet) loss on score differences, summed over attributes.

    For attribute a and a pair (i, j) with label y in {0, 1}: BCE(sigmoid(s_i - s_j), y);
    averaged over the pairs compared on a (label != -1), then summed over attributes. An
    attribute compared on no pair contributes 0.

    Args:
        scores_i: rank scores of the first meshes, shape (P, A) or (P,).
        scores_j: rank scores of the second meshes, same shape.
        labels: 1 (i has more), 0 (i has less) or -1 (not compared), same shape; any dtype.

    Returns:
        Scalar loss.
    """
    if scores_i.shape != scores_j.shape or labels.shape != scores_i.shape:
        raise ValueError(
            f"scores and labels must share a shape, got {tuple(scores_i.shape)}, "
            f"{tuple(scores_j.shape)} and {tuple(labels.shape)}"
        )
    if scores_i.dim() == 1:
        scores_i, scores_j, labels = scores_i[:, None], scores_j[:, None], labels[:, None]
    compared = labels != NOT_COMPARED  # (P, A)
    target = (labels == 1).to(scores_i.dtype)
    per_pair = F.binary_cross_entropy_with_logits(scores_i - scores_j, target, reduction="none")
    per_pair = torch.where(compared, per_pair, torch.zeros_like(per_pair))  # (P, A)
    counts = compared.sum(dim=0).clamp_min(1).to(per_pair.dtype)  # (A,)
    return (per_pair.sum(dim=0) / counts).sum()


def generator_ranking_loss(
    scores_1: Tensor, scores_2: Tensor, attributes_1: Tensor, attributes_2: Tensor
) -> Tensor:
    """Rank loss of generated pairs with labels 1[r1 > r2] (every attribute compared).

    Args:
        scores_1: D's rank scores of G(z1, r1), shape (P, A).
        scores_2: D's rank scores of G(z2, r2), shape (P, A).
        attributes_1: r1, shape (P, A).
        attributes_2: r2, shape (P, A).

    Returns:
        Scalar loss.
    """
    labels = (attributes_1 > attributes_2).to(torch.int8)
    return ranking_loss(scores_1, scores_2, labels)


def ranking_accuracy(scores_i: Tensor, scores_j: Tensor, labels: Tensor) -> Tensor:
    """Fraction of compared pairs ordered correctly, per attribute (ties count as wrong).

    Args:
        scores_i: shape (P, A) or (P,).
        scores_j: same shape.
        labels: 1, 0 or -1 (not compared), same shape.

    Returns:
        Accuracy per attribute, shape (A,) (NaN for an attribute with no compared pair).
    """
    if scores_i.dim() == 1:
        scores_i, scores_j, labels = scores_i[:, None], scores_j[:, None], labels[:, None]
    compared = labels != NOT_COMPARED
    diff = scores_i - scores_j
    correct = ((diff > 0) & (labels == 1)) | ((diff < 0) & (labels == 0))
    return (correct & compared).sum(0).double() / compared.sum(0).double()
