"""AtlasNet with a ranker (Groueix et al. 2018, extended as in the Rank3DGAN paper §5).

Each mesh becomes a cloud of ``points`` surface samples. A PointNet encoder maps a cloud to a
shape code c; K patch decoders map points uv of the unit square, with [c, r], to 3D points, so
the K patches cover the shape. The ranker is a separate PointNet giving one score per attribute.

Training reads top to bottom in two phases:

1. the ranker learns the training pairs (``ranking_loss``) and is frozen; its scores give each
   training mesh a level among the real scores, r = 2 level - 1;
2. encoder and decoder learn Chamfer(D(E(x), r_x), x) + nu L_rank, where L_rank is
   ``generator_ranking_loss`` of the ranker's scores of D(c, r1) and D(c, r2), r1, r2 ~ U(-1, 1),
   on the same code: r must move the score the way it says.

Then a Gaussian is fitted to the training codes, so z ~ N(0, I) gives c = mean + L z, and G(z, r)
is the K decoded patches of a g x g uv grid, triangulated into one mesh.

All clouds live in one fixed box of the training meshes (never one per mesh): metric size, the
thing weight and height sliders change, survives, and the decoder's tanh spans the box.

The pieces (patch meshes, clouds and the box, PointNet, PatchDecoder, ``chamfer_loss``, the code
Gaussian) are in :mod:`rank3dgan.baselines.atlasnet_nets` and re-exported here; this module holds
the config and presets, ``build_networks``, training and the loaded ``AtlasNetModel``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from rank3dgan.baselines.atlasnet_nets import (
    BOX_MARGIN,
    PatchDecoder,
    PointNet,
    chamfer_loss,
    denormalise,
    fit_box,
    fit_code_gaussian,
    normalise,
    patch_faces,
    patch_mesh,
    sample_clouds,
    uv_grid,
)
from rank3dgan.baselines.common import (
    BaselineError,
    BaselineModel,
    score_levels,
    state_part,
    training_pairs,
)
from rank3dgan.models.losses import generator_ranking_loss, ranking_accuracy, ranking_loss

__all__ = [
    "BOX_MARGIN",
    "PRESETS",
    "AtlasNetConfig",
    "AtlasNetModel",
    "PatchDecoder",
    "PointNet",
    "atlasnet_config",
    "build_networks",
    "chamfer_loss",
    "config_dict",
    "denormalise",
    "fit_box",
    "fit_code_gaussian",
    "normalise",
    "patch_faces",
    "patch_mesh",
    "sample_clouds",
    "train_atlasnet",
    "uv_grid",
]


@dataclass(frozen=True)
class AtlasNetConfig:
    """Settings of the AtlasNet baseline (defaults: the paper's scale)."""

    points: int = 2500
    """Surface points sampled once per mesh, by area, with a fixed seed."""
    train_points: int = 2500
    """Points per cloud used per step (a fresh random subset of ``points``), for the Chamfer
    loss, the ranker and the codes; the decoder emits K * (train_points // K) points."""
    patches: int = 25
    """K, the number of patch decoders."""
    encoder_widths: tuple[int, ...] = (64, 128, 1024)
    """Widths of the encoder's shared per-point MLP (BN + ReLU), before the max pool."""
    bottleneck: int = 1024
    """Size of the shape code (the latent z)."""
    decoder_widths: tuple[int, ...] = (1024, 512, 256, 128)
    """Hidden widths of each patch MLP [uv, code, r] -> 3."""
    ranker_widths: tuple[int, ...] = (64, 128, 1024)
    """Widths of the ranker's per-point MLP, before the max pool."""
    ranker_head: tuple[int, ...] = (256,)
    """Hidden widths of the ranker's MLP from the pooled feature to the A scores."""
    batch_size: int = 32
    """Clouds per step (phase 2) and pairs per step (phase 1)."""
    lr: float = 1e-3
    """Adam learning rate of both phases."""
    ranker_steps: int = 5000
    """Phase 1: ranker steps on the training pairs."""
    steps: int = 30000
    """Phase 2: encoder and decoder steps."""
    rank_weight: float = 0.01
    """nu, the weight of the ranking loss in phase 2. The Chamfer term is ~3e-3 (box units) and
    the ranker is frozen, with no critic to keep outputs real: on anny-body-lite nu = 1 games
    the ranker (bodies twice as deep, held-out Chamfer 4x worse), while nu = 0.01 orders the
    scores as well (same final rank loss, 0.04)."""
    grid: int = 10
    """g: each output patch is a g x g uv grid (2 (g-1)^2 triangles)."""
    seed: int = 0
    """Seed of the point samples, initial weights, batches and uv samples."""
    log_every: int = 100
    """Steps between progress lines."""


PRESETS: dict[str, AtlasNetConfig] = {
    # One CPU thread, 3000 anny-body-lite meshes: 0.22 s/step (ranker), 0.41-0.49 s/step
    # (AtlasNet) on a shared 2-core machine, ~1 min of sampling and scoring: ~18 min in all.
    "cpu-atlasnet": AtlasNetConfig(
        train_points=512,
        patches=8,
        encoder_widths=(64, 128, 256),
        bottleneck=128,
        decoder_widths=(128, 128, 64),
        ranker_widths=(32, 64, 128),
        ranker_head=(64,),
        batch_size=16,
        ranker_steps=400,
        steps=2000,
        grid=12,
    ),
    "paper-atlasnet": AtlasNetConfig(),
}

# --- networks ------------------------------------------------------------------------------


def build_networks(
    config: AtlasNetConfig, attributes: int
) -> tuple[PointNet, PatchDecoder, PointNet]:
    """Encoder, decoder and ranker of a config, for A = ``attributes`` scores."""
    encoder = PointNet(config.encoder_widths, (), config.bottleneck)
    decoder = PatchDecoder(config.patches, config.bottleneck + attributes, config.decoder_widths)
    ranker = PointNet(config.ranker_widths, config.ranker_head, attributes)
    return encoder, decoder, ranker


# --- training ------------------------------------------------------------------------------


@torch.no_grad()
def _apply(net: nn.Module, clouds: Tensor, chunk: int = 64) -> Tensor:
    """A PointNet in eval mode on (N, P, 3) clouds in chunks -> (N, out)."""
    net.eval()
    return torch.cat([net(clouds[s : s + chunk]) for s in range(0, len(clouds), chunk)])


def _holdout_accuracy(dataset: Any, scores: Tensor) -> dict[str, float]:
    """The ranker's accuracy on the held-out pairs, per attribute (NaN without any)."""
    names = dataset.attribute_names
    try:
        i, j, labels = training_pairs(dataset, split=1)
    except BaselineError:
        return {name: float("nan") for name in names}
    i, j, labels = (torch.from_numpy(a).to(scores.device) for a in (i, j, labels))
    acc = ranking_accuracy(scores[i], scores[j], labels)
    return {name: float(a) for name, a in zip(names, acc.cpu(), strict=True)}


def _progress(log: Callable[[str], None] | None, phase: str, step: int, total: int,
              losses: dict[str, deque], started: float, every: int) -> None:  # fmt: skip
    if log is None or (step % every and step != total):
        return
    parts = " ".join(f"{k} {np.mean(v):.5f}" for k, v in losses.items())
    log(f"{phase} step {step}/{total} {parts} {(time.perf_counter() - started) / step:.3f} s/step")


def _train_ranker(
    ranker: PointNet,
    x_all: Tensor,
    pairs: tuple[Tensor, Tensor, Tensor],
    config: AtlasNetConfig,
    gen: torch.Generator,
    log: Callable[[str], None] | None,
) -> float:
    """Phase 1: the ranker learns the training pairs (i, j, labels) on random point subsets.

    Args:
        ranker: the PointNet ranker, on the device of ``x_all``.
        x_all: (N, points, 3) every mesh's cloud in box units.
        pairs: the training pairs' mesh indices (P,), (P,) and labels (P, A), on the CPU.
        config: the settings.
        gen: the training's random stream (batches and subsets draw from it in order).
        log: progress lines.

    Returns:
        The mean ranking loss of the last 50 steps (NaN without steps).
    """
    dev = x_all.device
    pi, pj, plabels = pairs
    b, npts = config.batch_size, config.train_points
    ranker.train()
    opt = torch.optim.Adam(ranker.parameters(), lr=config.lr)
    losses = {"rank": deque(maxlen=50)}
    phase_start = time.perf_counter()
    for step in range(1, config.ranker_steps + 1):
        pick = torch.randint(len(pi), (b,), generator=gen)
        sub = torch.randperm(config.points, generator=gen)[:npts].to(dev)
        pair = torch.cat([pi[pick], pj[pick]]).to(dev)
        s = ranker(x_all[pair][:, sub])  # (2B, A)
        loss = ranking_loss(s[:b], s[b:], plabels[pick].to(dev))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses["rank"].append(loss.item())
        _progress(log, "ranker", step, config.ranker_steps, losses, phase_start, config.log_every)
    return float(np.mean(losses["rank"])) if losses["rank"] else float("nan")


def _train_autoencoder(
    encoder: PointNet,
    decoder: PatchDecoder,
    ranker: PointNet,
    x_all: Tensor,
    r_all: Tensor,
    train: np.ndarray,
    config: AtlasNetConfig,
    gen: torch.Generator,
    log: Callable[[str], None] | None,
) -> dict[str, deque]:
    """Phase 2: Chamfer to the input at its own r, plus nu times the ranking loss of r1 vs r2
    on one code, judged by the frozen ranker.

    Args:
        encoder, decoder: the networks that learn, on the device of ``x_all``.
        ranker: the frozen ranker.
        x_all: (N, points, 3) every mesh's cloud in box units.
        r_all: (N, A) each training mesh's r = 2 level - 1 (zero elsewhere).
        train: (N_train,) indices of the training meshes.
        config: the settings.
        gen: the training's random stream, continuing from phase 1.
        log: progress lines.

    Returns:
        The last 50 steps' losses, under "chamfer" (box units) and "rank".
    """
    dev = x_all.device
    b, npts, attributes = config.batch_size, config.train_points, r_all.shape[1]
    encoder.train()
    decoder.train()
    opt = torch.optim.Adam([*encoder.parameters(), *decoder.parameters()], lr=config.lr)
    losses = {"chamfer": deque(maxlen=50), "rank": deque(maxlen=50)}
    per_patch = npts // config.patches
    phase_start = time.perf_counter()
    for step in range(1, config.steps + 1):
        pick = torch.from_numpy(train)[torch.randint(len(train), (b,), generator=gen)].to(dev)
        sub = torch.randperm(config.points, generator=gen)[:npts].to(dev)
        x = x_all[pick][:, sub]  # (B, P, 3)
        uv = torch.rand(config.patches, per_patch, 2, generator=gen).to(dev)
        r12 = (torch.rand(2 * b, attributes, generator=gen) * 2 - 1).to(dev)  # (2B, A)
        code = encoder(x)  # (B, L)
        latent = torch.cat([code.repeat(3, 1), torch.cat([r_all[pick], r12])], dim=1)
        y = decoder(latent, uv).reshape(3 * b, -1, 3)  # (3B, K n, 3): x's r, then r1, r2
        rec = chamfer_loss(y[:b], x).mean()
        s = ranker(y[b:])  # (2B, A)
        rank = generator_ranking_loss(s[:b], s[b:], r12[:b], r12[b:])
        loss = rec + config.rank_weight * rank
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses["chamfer"].append(rec.item())
        losses["rank"].append(rank.item())
        _progress(log, "atlasnet", step, config.steps, losses, phase_start, config.log_every)
    return losses


def train_atlasnet(
    dataset: Any,
    config: AtlasNetConfig,
    device: str = "cpu",
    log: Callable[[str], None] | None = None,
) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Train the AtlasNet baseline on a dataset's training meshes and pairs.

    Args:
        dataset: a ``rank3dgan.data.Dataset`` (verts, faces, mesh_split, pairs,
            attribute_names).
        config: the settings.
        device: where the networks train.
        log: called with a progress line every ``log_every`` steps.

    Returns:
        The checkpoint state (networks under ``encoder.``, ``decoder.``, ``ranker.``; the box;
        the code Gaussian; the real training scores) and the record (seconds, steps, final
        losses, held-out pair accuracy of the ranker, parameter count).

    Raises:
        BaselineError: inconsistent sizes, too few training meshes, or no training pairs.
    """
    start = time.perf_counter()
    if not 0 < config.train_points <= config.points or config.train_points < config.patches:
        raise BaselineError(
            f"need patches ({config.patches}) <= train_points ({config.train_points}) <= "
            f"points ({config.points})"
        )
    dev = torch.device(device)
    names = tuple(dataset.attribute_names)
    train = np.flatnonzero(np.asarray(dataset.mesh_split) == 0)
    if len(train) < 2:
        raise BaselineError(f"{dataset.path}: AtlasNet needs at least 2 training meshes")
    pairs = tuple(torch.from_numpy(a) for a in training_pairs(dataset, split=0))
    clouds = sample_clouds(dataset.verts, np.asarray(dataset.faces), config.points, config.seed)
    centre, half = fit_box(clouds[train])
    box_centre, box_half = torch.tensor(centre).float(), torch.tensor(half).float()
    x_all = normalise(torch.from_numpy(clouds), box_centre, box_half).to(dev)  # (N, points, 3)
    gen = torch.Generator().manual_seed(config.seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        encoder, decoder, ranker = (n.to(dev) for n in build_networks(config, len(names)))
    npts = config.train_points

    # Phase 1: the ranker learns the training pairs, then is frozen.
    ranker_loss = _train_ranker(ranker, x_all, pairs, config, gen, log)
    ranker.requires_grad_(False)
    scores = _apply(ranker, x_all[:, :npts])  # (N, A), as every later score: npts points
    real_scores = scores[torch.from_numpy(train).to(dev)]
    r_all = torch.zeros(len(x_all), len(names), device=dev)
    r_all[torch.from_numpy(train).to(dev)] = 2 * score_levels(real_scores, real_scores) - 1

    # Phase 2: Chamfer to the input at its own r, plus the ranking loss of r1 vs r2 on one code.
    losses = _train_autoencoder(encoder, decoder, ranker, x_all, r_all, train, config, gen, log)

    codes = _apply(encoder, x_all[torch.from_numpy(train).to(dev), :npts])  # (N_train, L)
    decoder.eval()
    code_mean, code_chol = fit_code_gaussian(codes.cpu())
    state = {f"encoder.{k}": v for k, v in encoder.state_dict().items()}
    state |= {f"decoder.{k}": v for k, v in decoder.state_dict().items()}
    state |= {f"ranker.{k}": v for k, v in ranker.state_dict().items()}
    state |= {
        "box_centre": box_centre,
        "box_half": box_half,
        "code_mean": code_mean,
        "code_chol": code_chol,
        "real_scores": real_scores,
    }
    state = {k: v.detach().cpu().clone() for k, v in state.items()}
    chamfer_box = float(np.mean(losses["chamfer"])) if losses["chamfer"] else float("nan")
    record = {
        "train_seconds": time.perf_counter() - start,
        "ranker_steps": config.ranker_steps,
        "steps": config.steps,
        "final_ranker_loss": ranker_loss,
        "final_chamfer": chamfer_box,
        "final_chamfer_m2": chamfer_box * half**2,
        "final_rank_loss": float(np.mean(losses["rank"])) if losses["rank"] else float("nan"),
        "holdout_pair_accuracy": _holdout_accuracy(dataset, scores),
        "parameters": sum(p.numel() for n in (encoder, decoder, ranker) for p in n.parameters()),
    }
    return state, record


# --- the loaded model ----------------------------------------------------------------------


class AtlasNetModel(BaselineModel):
    """A loaded AtlasNet baseline: meshes of K triangulated patches, their own topology.

    z is (B, bottleneck) ~ N(0, I), r is (B, A) in [-1, 1]; points and meshes are in metres.
    """

    kind = "atlasnet"
    fixed_topology = False

    def __init__(
        self,
        state: dict[str, Tensor],
        attribute_names: tuple[str, ...],
        config: dict[str, Any],
        record: dict[str, Any],
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(attribute_names, config, record, device)
        self.settings = atlasnet_config(config)
        self.encoder, self.decoder, self.ranker = build_networks(
            self.settings, len(attribute_names)
        )
        for prefix, net in (("encoder.", self.encoder), ("decoder.", self.decoder),
                            ("ranker.", self.ranker)):  # fmt: skip
            net.load_state_dict(state_part(state, prefix))
            net.to(self.device).eval().requires_grad_(False)
        s = {k: v.to(self.device) for k, v in state.items() if "." not in k}
        self.box_centre, self.box_half = s["box_centre"], s["box_half"]
        self.code_mean, self.code_chol = s["code_mean"], s["code_chol"]
        self.real_scores = s["real_scores"]
        self.latent_dim = self.settings.bottleneck
        self.step = int(record.get("ranker_steps", 0)) + int(record.get("steps", 0))
        g, k = self.settings.grid, self.settings.patches
        self.faces = patch_mesh(np.zeros((k, g * g, 3), dtype=np.float32))[1]
        """(K 2 (g-1)^2, 3) int64, the faces every output mesh shares."""

    def codes(self, z: Tensor) -> Tensor:
        """(B, L) latents -> (B, L) shape codes mean + L z."""
        z = torch.as_tensor(z, dtype=torch.float32, device=self.device)
        return self.code_mean + z @ self.code_chol.T

    def latents(self, codes: Tensor) -> Tensor:
        """(B, L) shape codes -> (B, L) latents, the inverse of ``codes``."""
        d = (codes - self.code_mean).T  # (L, B)
        return torch.linalg.solve_triangular(self.code_chol, d, upper=False).T

    def _decode(self, z: Tensor, r: Tensor | float | None, uv: Tensor) -> Tensor:
        """(B, L), r, uv (K, P, 2) -> (B, K, P, 3) metres."""
        c = self.codes(z)
        y = self.decoder(torch.cat([c, self._r(c, r)], dim=1), uv.to(self.device))
        return denormalise(y, self.box_centre, self.box_half)

    @torch.no_grad()
    def points(
        self, z: Tensor, r: Tensor | float | None = None, count: int = 2500, seed: int = 0
    ) -> Tensor:
        """Decoded points of G(z, r) at random uv (a seeded draw: the same every call).

        Returns:
            (B, count, 3) metres, spread evenly over the K patches.
        """
        k = self.settings.patches
        gen = torch.Generator().manual_seed(seed)
        per_patch = -(-count // k)
        uv = torch.rand(k, per_patch, 2, generator=gen)
        keep = torch.randperm(k * per_patch, generator=gen)[:count].to(self.device)
        y = self._decode(z, r, uv)  # (B, K, n, 3)
        return y.reshape(len(y), -1, 3)[:, keep]

    @torch.no_grad()
    def mesh_list(
        self, z: Tensor, r: Tensor | float | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Meshes of G(z, r): per code, verts (K g^2, 3) float32 metres, faces (F, 3) int64."""
        k, g = self.settings.patches, self.settings.grid
        uv = torch.from_numpy(uv_grid(g))[None].expand(k, -1, -1)  # (K, g^2, 2)
        y = self._decode(z, r, uv).cpu().numpy()  # (B, K, g^2, 3)
        return [(patch_mesh(grid)[0], self.faces) for grid in y]

    def _box(self, points: Tensor) -> Tensor:
        p = torch.as_tensor(points, dtype=torch.float32, device=self.device)
        return normalise(p[None] if p.dim() == 2 else p, self.box_centre, self.box_half)

    @torch.no_grad()
    def rank(self, points: Tensor) -> Tensor:
        """(B, P, 3) clouds in metres -> (B, A) ranker scores. They compare with the real ones
        (``real_scores``) at P = ``train_points``, the count the ranker learnt with."""
        return self.ranker(self._box(points))

    @torch.no_grad()
    def encode_points(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """(z, r) of real clouds (B, P, 3) metres (best at P = ``train_points``): z (B, L) the
        encoder's code in latent coordinates (``codes(z)`` is the code, so ``points(z, r)``
        reconstructs the cloud), r (B, A) its scores' levels among the real ones, in [-1, 1]."""
        x = self._box(points)
        r = score_levels(self.real_scores, self.ranker(x)) * 2 - 1
        return self.latents(self.encoder(x)), r


def atlasnet_config(values: dict[str, Any]) -> AtlasNetConfig:
    """An AtlasNetConfig from a dict (lists become tuples), refusing unknown fields."""
    known = {f.name: f for f in fields(AtlasNetConfig)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise BaselineError(
            f"unknown atlasnet setting(s) {', '.join(unknown)}; known: {sorted(known)}"
        )
    base = AtlasNetConfig()
    clean = {k: tuple(v) if isinstance(getattr(base, k), tuple) else v for k, v in values.items()}
    return replace(base, **clean)


def config_dict(config: AtlasNetConfig) -> dict[str, Any]:
    """The checkpoint form of a config (``atlasnet_config`` reads it back)."""
    return asdict(config)
