"""One training step of each network (paper §3; docs/architecture.md).

The loop (:mod:`rank3dgan.training.loop`) does the bookkeeping (config, checkpoints, logs,
evaluation); these functions do the arithmetic of one step each and return the step's losses
as tensors for logging:

- :func:`chart_critic_step`: L_D = mean D(G(z, r)) - mean D(x) + lambda GP + L_rank(real pairs);
- :func:`coefficient_critic_step`: the same on the basis coefficients, with the coefficient
  critic D_c (:mod:`rank3dgan.models.coefficient_critic`);
- :func:`generator_step`: L_G = -mean D(G(z, r)) + nu L_rank(G pairs, 1[r1 > r2]), plus the
  coefficient critic's terms and the least-change penalty when they are on;
- :func:`encoder_step`: ||G(E(x)) - x||^2 on real charts (+ ||E(G(z, r)) - (z, r)||^2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor
from torch.nn import functional as F

from rank3dgan.charts.normalize import ChartNormalizer
from rank3dgan.models.latent_start import QUANTILE_CLIP
from rank3dgan.models.losses import (
    generator_ranking_loss,
    gradient_penalty,
    nonsaturating_critic_loss,
    nonsaturating_generator_loss,
    r1_penalty,
    ranking_loss,
    wgan_critic_loss,
    wgan_generator_loss,
)
from rank3dgan.trained.calibration import interp
from rank3dgan.trained.config import TrainConfig
from rank3dgan.trained.scorer import AttributeScorer
from rank3dgan.training import distributed
from rank3dgan.training.data import ChartData


@dataclass
class StepContext:
    """What every step reads: the run's config, data and randomness (built once by the loop)."""

    config: TrainConfig
    data: ChartData
    norm: ChartNormalizer
    device: torch.device
    process: distributed.Process
    generator: torch.Generator
    """Seeds batches, z, r and the penalty's interpolation."""
    draw: Callable[[int, torch.Generator], tuple[Tensor, Tensor]]
    """(count, generator) -> z (count, latent_dim), r (count, A) on the device."""
    batch: int
    """Singles per process."""
    pairs: int
    """Real pairs per process (0 for an unconditional run)."""
    num_attributes: int
    real_coefficients: Tensor | None = None
    """The whitened basis coefficients of every dataset mesh, (N, K) on the device (what the
    coefficient critic reads)."""

    scorer: AttributeScorer | None = None
    """The real-data scorer of the quantile loss (``quantile_weight`` > 0), on the device."""

    def quantile_loss(self, verts: Tensor, r: Tensor) -> Tensor:
        """:func:`quantile_loss` with the run's scorer."""
        return quantile_loss(self.scorer, verts, r)

    def real_charts(self, index: Tensor) -> Tensor:
        """Normalised charts (B, K, 3, n, n) of meshes ``index``."""
        return self.norm.normalize(self.data.raw(index))


def quantile_loss(scorer: AttributeScorer, verts: Tensor, r: Tensor) -> Tensor:
    """mean(((s(verts) - S((r + 1) / 2)) / sd)^2) over samples and attributes (see
    ``TrainConfig.quantile_weight``): s the scorer, S its training scores' quantile function
    (quantiles clipped to ``QUANTILE_CLIP``, [0.02, 0.98]), sd their std.

    Args:
        scorer: the real-data scorer, on verts' device.
        verts: (B, V, 3) G's meshes.
        r: (B, A) G's r.
    """
    sorted_scores = scorer.sorted_scores.to(verts)
    grid = torch.linspace(0, 1, sorted_scores.shape[1], device=verts.device)
    q = ((r + 1) / 2).clamp(*QUANTILE_CLIP)
    target = torch.stack(
        [interp(q[:, a], grid, sorted_scores[a]) for a in range(r.shape[1])], dim=1
    )
    spread = sorted_scores.std(dim=1).clamp_min(1e-12)
    return ((scorer.score(verts) - target) / spread).square().mean()


def adversarial_critic_terms(
    cfg: TrainConfig,
    critic: Callable[..., Tensor],
    real: tuple[Tensor, ...],
    fake: tuple[Tensor, ...],
    real_scores: Tensor,
    fake_scores: Tensor,
    alpha: Tensor,
) -> tuple[Tensor, Tensor]:
    """The critic's adversarial loss and its penalty under ``cfg.adversarial_loss``.

    Args:
        critic: inputs (positional, as ``real``) -> WGAN scores (B,), for the penalty.
        real, fake: the critic's inputs, each (B, ...).
        real_scores, fake_scores: (B,) its scores of them.
        alpha: (B,) interpolation weights of the WGAN-GP penalty.

    Returns:
        The loss (Wasserstein or logistic) and the penalty (WGAN-GP or R1), scalars.
    """
    if cfg.adversarial_loss == "non-saturating":
        return (
            nonsaturating_critic_loss(real_scores, fake_scores),
            r1_penalty(critic, real, cfg.r1_weight),
        )
    return (
        wgan_critic_loss(real_scores, fake_scores),
        gradient_penalty(critic, real, fake, cfg.gp_weight, alpha),
    )


def adversarial_generator_loss(cfg: TrainConfig, fake_scores: Tensor) -> Tensor:
    """G's adversarial loss of the critic's (B,) scores under ``cfg.adversarial_loss``."""
    if cfg.adversarial_loss == "non-saturating":
        return nonsaturating_generator_loss(fake_scores)
    return wgan_generator_loss(fake_scores)


def chart_critic_step(ctx: StepContext, G, D, opt: torch.optim.Optimizer) -> dict[str, Tensor]:
    """One step of the chart critic: WGAN-GP on singles + logistic rank loss on fresh real pairs.

    Returns:
        ``{"critic", "wgan", "gp"}`` and, with pairs, ``{"rank_real", "rank_i", "rank_j",
        "labels"}``, detached.
    """
    cfg, b, dev, gen = ctx.config, ctx.batch, ctx.device, ctx.generator
    real = ctx.real_charts(ctx.data.sample_meshes(b, gen))
    z, r = ctx.draw(b, gen)
    with torch.no_grad():
        fake = G(z, r).charts
    if ctx.pairs:
        i, j, labels = ctx.data.sample_pairs(ctx.pairs, gen)
        pairs = ctx.real_charts(torch.cat((i, j)))
    else:
        pairs = real[:0]
    out = D(torch.cat((real, fake, pairs)))  # one pass: real singles, generated, real pairs
    alpha = torch.rand(b, generator=gen).to(dev)
    loss_wgan, loss_gp = adversarial_critic_terms(
        cfg, lambda x: D(x).score, (real,), (fake,), out.score[:b], out.score[b : 2 * b], alpha
    )
    loss = loss_wgan + loss_gp
    logs: dict[str, Tensor] = {"wgan": loss_wgan, "gp": loss_gp}
    if ctx.pairs:
        rank_i, rank_j = out.rank[2 * b :].chunk(2)
        labels = labels.to(dev)
        logs["rank_real"] = ranking_loss(rank_i, rank_j, labels)
        loss = loss + logs["rank_real"]
        logs.update(rank_i=rank_i, rank_j=rank_j, labels=labels)
    _apply(loss, opt, D, ctx.process)
    logs["critic"] = loss
    return {k: v.detach() for k, v in logs.items()}


def coefficient_critic_step(
    ctx: StepContext, G, Dc, opt: torch.optim.Optimizer
) -> dict[str, Tensor]:
    """One step of the coefficient critic on whitened basis coefficients.

    Real and generated batches go through separate calls (minibatch std is per group); the
    penalty's interpolates are a third group. With pairs, its rank head learns the real pairs.

    Returns:
        ``{"coef_critic", "coef_wgan", "coef_gp"}`` (+ ``"coef_rank_real"``), detached.
    """
    cfg, b, dev, gen = ctx.config, ctx.batch, ctx.device, ctx.generator
    real = ctx.real_coefficients[ctx.data.sample_meshes(b, gen).to(dev)]  # (b, K)
    z, r = ctx.draw(b, gen)
    with torch.no_grad():
        fake = G.coefficients(z, r)  # no charts: the critic does not read them
    alpha = torch.rand(b, generator=gen).to(dev)
    loss_wgan, loss_gp = adversarial_critic_terms(
        cfg, lambda x: Dc(x).score, (real,), (fake,), Dc(real).score, Dc(fake).score, alpha
    )
    loss = loss_wgan + loss_gp
    logs = {"coef_wgan": loss_wgan, "coef_gp": loss_gp}
    if ctx.pairs:
        i, j, labels = ctx.data.sample_pairs(ctx.pairs, gen)
        rank = Dc(ctx.real_coefficients[torch.cat((i, j)).to(dev)]).rank
        logs["coef_rank_real"] = ranking_loss(*rank.chunk(2), labels.to(dev))
        loss = loss + logs["coef_rank_real"]
    _apply(loss, opt, Dc, ctx.process)
    logs["coef_critic"] = loss
    return {k: v.detach() for k, v in logs.items()}


def generator_step(
    ctx: StepContext,
    G,
    D,
    Dc,
    opt: torch.optim.Optimizer,
    use_chart_critic: bool,
) -> dict[str, Tensor]:
    """One generator step: fool the critics and order generated pairs by r.

    The first ``2 * (batch // 2)`` samples form pairs (sample p with p + batch // 2), sharing z
    with ``pairs_share_z``.

    Args:
        D: the chart critic, used when ``use_chart_critic``.
        Dc: the coefficient critic or None.
        use_chart_critic: add the chart critic's WGAN and rank terms (every
            ``chart_critic_every`` steps).

    Returns:
        ``{"generator"}`` and the terms that are on (``"rank_fake"``, ``"coef_generator"``,
        ``"coef_rank_fake"``, ``"quantile"``, ``"least_change"``), plus the chart critic's
        rank scores of the pairs and their r (``"g_rank_1", "g_rank_2", "g_r_1", "g_r_2"``) for
        the accuracy log, all detached.
    """
    cfg, b = ctx.config, ctx.batch
    z, r = ctx.draw(b, ctx.generator)
    half = b // 2
    if cfg.pairs_share_z:
        z = torch.cat((z[:half], z[:half], z[2 * half :]))
    nets = [n for n in (D if use_chart_critic else None, Dc) if n is not None]
    for net in nets:
        net.requires_grad_(False)
    out = G(z, r)
    loss = torch.zeros((), device=ctx.device)
    logs: dict[str, Tensor] = {}
    r1, r2 = r[:half], r[half : 2 * half]
    if use_chart_critic:
        scored = D(out.charts)
        loss = loss + adversarial_generator_loss(cfg, scored.score)
        if ctx.num_attributes:
            logs["rank_fake"] = generator_ranking_loss(
                scored.rank[:half], scored.rank[half : 2 * half], r1, r2
            )
            loss = loss + logs["rank_fake"]  # nu = 1, the paper's
            logs.update(g_rank_1=scored.rank[:half], g_rank_2=scored.rank[half : 2 * half])
    if Dc is not None:
        scored = Dc(out.coefficients)
        logs["coef_generator"] = adversarial_generator_loss(cfg, scored.score)
        loss = loss + cfg.coefficient_critic_weight * logs["coef_generator"]
        if ctx.num_attributes and cfg.coefficient_rank_weight > 0:
            logs["coef_rank_fake"] = generator_ranking_loss(
                scored.rank[:half], scored.rank[half : 2 * half], r1, r2
            )
            loss = loss + cfg.coefficient_rank_weight * logs["coef_rank_fake"]
    if cfg.quantile_weight > 0 and ctx.num_attributes:
        logs["quantile"] = ctx.quantile_loss(out.verts, r)
        loss = loss + cfg.quantile_weight * logs["quantile"]
    if cfg.least_change_weight > 0 and ctx.num_attributes:
        c = out.coefficients
        start_path = getattr(G, "start_path", None)  # a conditional start's own slider
        path = start_path(z, r) if start_path is not None else None
        if path is not None:
            c = c - path
        logs["least_change"] = (c[:half] - c[half : 2 * half]).square().sum(1).mean()
        loss = loss + cfg.least_change_weight * logs["least_change"]
    _apply(loss, opt, G, ctx.process)
    for net in nets:
        net.requires_grad_(True)
    logs.update(generator=loss, g_r_1=r1, g_r_2=r2)
    return {k: v.detach() for k, v in logs.items()}


def encoder_step(
    ctx: StepContext, G_ema, E, opt: torch.optim.Optimizer, generator: torch.Generator
) -> dict[str, Tensor]:
    """One encoder step, G frozen: ||G(E(x)) - x||^2 on real charts plus
    ||E(G(z, r)) - (z, r)||^2 on generated ones (which anchors r, as RankCGAN's encoder).

    Returns:
        ``{"loss", "reconstruction", "latent"}``, detached.
    """
    x = ctx.real_charts(ctx.data.sample_meshes(ctx.batch, generator))
    z, r = E(x)
    loss_rec = F.mse_loss(G_ema(z, r).charts, x)
    zs, rs = ctx.draw(ctx.batch, generator)
    with torch.no_grad():
        fake = G_ema(zs, rs).charts
    ze, re = E(fake)
    loss_latent = F.mse_loss(torch.cat((ze, re), 1), torch.cat((zs, rs), 1))
    loss = loss_rec + loss_latent
    logs = {"reconstruction": loss_rec, "latent": loss_latent}
    _apply(loss, opt, E, ctx.process)
    logs["loss"] = loss
    return {k: v.detach() for k, v in logs.items()}


@torch.no_grad()
def update_ema(ema: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    """ema <- decay * ema + (1 - decay) * model, parameter by parameter; buffers copied."""
    for e, p in zip(ema.parameters(), model.parameters(), strict=True):
        e.lerp_(p, 1.0 - decay)
    for e, b in zip(ema.buffers(), model.buffers(), strict=True):
        e.copy_(b)


def _apply(loss: Tensor, opt: torch.optim.Optimizer, net, process) -> None:
    opt.zero_grad(set_to_none=True)
    loss.backward()
    distributed.average_gradients(net, process)
    opt.step()


def generator_meshes(
    generator, z: Tensor, r: Tensor, norm: ChartNormalizer, lift: Tensor
) -> Tensor:
    """Meshes (B, V, 3) of G(z, r): straight from a basis G's coefficients (no charts made),
    else through :func:`generated_meshes`."""
    if hasattr(generator, "meshes"):
        return generator.meshes(z, r)
    return generated_meshes(generator(z, r), norm, lift)


def generated_meshes(out, norm: ChartNormalizer, lift: torch.Tensor) -> torch.Tensor:
    """Meshes (B, V, 3) of a GeneratorOutput: its own vertices when G makes them (basis
    output), else its charts denormalised and lifted by the cone-smoothed L."""
    from rank3dgan.geometry.torch_ops import lift_charts

    if out.verts is not None:
        return out.verts
    return lift_charts(lift, norm.denormalize(out.charts))
