"""The voxel 3D-GAN of Wu et al. (2016) with a rank head, trained as RankCGAN: the paper's
first comparison system.

Every mesh becomes an occupancy grid over one fixed box (the training meshes' bounding box
with a margin, so size and weight survive; cells are boxes when the sides differ). G maps
[z, r] through a linear layer to a 4^3 volume and up-convolutions (kernel 4, stride 2, batch
norm, ReLU) to a res^3 grid of occupancy probabilities (sigmoid); D mirrors it with strided
convolutions and leaky ReLU (no batch norm, for the gradient penalty) and has two heads: the
WGAN score and a rank score per attribute. Training is the project's: WGAN-GP, the logistic
rank loss on real pairs for D's rank head, and for G the rank loss of pairs G(z, r1), G(z, r2)
(same z) with labels 1[r1 > r2]. Meshes come from marching cubes at occupancy 0.5.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from rank3dgan.baselines.common import BaselineError, BaselineModel, state_part, training_pairs
from rank3dgan.geometry.voxelize import occupancy_mesh, voxelize
from rank3dgan.models.losses import (
    generator_ranking_loss,
    gradient_penalty,
    ranking_accuracy,
    ranking_loss,
    wgan_critic_loss,
    wgan_generator_loss,
)


@dataclass(frozen=True)
class VoxelConfig:
    """Settings of the voxel baseline."""

    resolution: int = 32
    """Cells per axis (a power of two, >= 8)."""
    latent_dim: int = 200
    """z size (Wu et al.: 200)."""
    widths: tuple[int, ...] = (256, 128, 64)
    """G's channels from the 4^3 volume up (one up-convolution each, then one to a channel);
    D uses them in reverse. There are log2(resolution / 4) of them."""
    batch_size: int = 32
    steps: int = 1000
    """Generator steps."""
    critic_steps: int = 2
    """D steps per G step."""
    lr: float = 1e-4
    betas: tuple[float, float] = (0.5, 0.9)
    gp_weight: float = 10.0
    rank_weight: float = 1.0
    """nu: weight of G's rank loss."""
    margin: float = 0.03
    """Metres added around the training meshes' bounding box."""
    seed: int = 0
    log_every: int = 50


PRESETS = {
    # ~2 s per step on one busy CPU thread (3D convolutions and the gradient penalty's double
    # backward dominate): 600 steps in about 20 minutes.
    "cpu-voxel": VoxelConfig(
        resolution=32, widths=(64, 32, 16), steps=600, batch_size=16, critic_steps=1, lr=2e-4
    ),
    "paper-voxel64": VoxelConfig(
        resolution=64, widths=(512, 256, 128, 64), steps=20000, batch_size=64, critic_steps=5
    ),
}


def voxel_config(values: dict[str, Any]) -> VoxelConfig:
    """A VoxelConfig from a dict (lists become tuples), refusing unknown fields or a
    resolution the widths do not reach."""
    known = set(asdict(VoxelConfig()))
    unknown = sorted(set(values) - known)
    if unknown:
        raise BaselineError(
            f"unknown voxel setting(s) {', '.join(unknown)}; known: {sorted(known)}"
        )
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    config = VoxelConfig(**values)
    levels = np.log2(config.resolution / 4)
    if config.resolution < 8 or levels != int(levels) or int(levels) != len(config.widths):
        raise BaselineError(
            f"voxel resolution {config.resolution} needs log2(resolution / 4) widths (a power of "
            f"two >= 8); got widths {config.widths}"
        )
    return config


class VoxelGenerator(nn.Module):
    """G(z, r): (B, latent_dim), (B, A) -> (B, 1, R, R, R) occupancy probabilities."""

    def __init__(self, latent_dim: int, num_attributes: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.widths = widths
        self.fc = nn.Linear(latent_dim + num_attributes, widths[0] * 4**3)
        self.bn0 = nn.BatchNorm3d(widths[0])
        layers: list[nn.Module] = []
        for c_in, c_out in zip(widths, widths[1:], strict=False):
            layers += [nn.ConvTranspose3d(c_in, c_out, 4, 2, 1), nn.BatchNorm3d(c_out), nn.ReLU()]
        layers.append(nn.ConvTranspose3d(widths[-1], 1, 4, 2, 1))
        self.up = nn.Sequential(*layers)

    def forward(self, z: Tensor, r: Tensor) -> Tensor:
        x = self.fc(torch.cat((z, r), dim=1)).reshape(len(z), self.widths[0], 4, 4, 4)
        return torch.sigmoid(self.up(torch.relu(self.bn0(x))))


class VoxelCritic(nn.Module):
    """D(x): (B, 1, R, R, R) -> WGAN scores (B,) and rank scores (B, A)."""

    def __init__(self, num_attributes: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        chans = (1, *reversed(widths))
        layers: list[nn.Module] = []
        for c_in, c_out in zip(chans, chans[1:], strict=False):
            layers += [nn.Conv3d(c_in, c_out, 4, 2, 1), nn.LeakyReLU(0.2)]
        self.body = nn.Sequential(*layers)
        flat = chans[-1] * 4**3
        self.score_head = nn.Linear(flat, 1)
        self.rank_head = nn.Linear(flat, max(num_attributes, 1))

    def features(self, x: Tensor) -> Tensor:
        return self.body(x).flatten(1)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        f = self.features(x)
        return self.score_head(f)[:, 0], self.rank_head(f)


def grid_box(verts: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, V, 3) meshes -> the box lo (3,), hi (3,) that holds all of them plus ``margin``."""
    v = np.asarray(verts)
    return v.min(axis=(0, 1)) - margin, v.max(axis=(0, 1)) + margin


def voxelize_all(
    verts: np.ndarray, faces: np.ndarray, lo: np.ndarray, hi: np.ndarray, res: int
) -> np.ndarray:
    """(N, V, 3) meshes on shared faces -> (N, R, R, R) uint8 occupancy."""
    out = np.empty((len(verts), res, res, res), dtype=np.uint8)
    for n in range(len(verts)):
        out[n] = voxelize(verts[n], faces, lo, hi, res)
    return out


def _real(grids: Tensor, idx: np.ndarray, dev: torch.device) -> Tensor:
    """(N, R, R, R) uint8 grids, (B,) indices -> (B, 1, R, R, R) float32 on ``dev``."""
    return grids[idx].to(dev, torch.float32)[:, None]


def _draw(n: int, latent_dim: int, num_attr: int, dev: torch.device) -> tuple[Tensor, Tensor]:
    """z ~ N(0, I) (n, latent_dim) and r ~ U(-1, 1) (n, A), from the global torch stream."""
    return torch.randn(n, latent_dim, device=dev), torch.rand(n, num_attr, device=dev) * 2 - 1


def _critic_step(
    G: VoxelGenerator,
    D: VoxelCritic,
    opt_d: torch.optim.Optimizer,
    grids: Tensor,
    train: np.ndarray,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
    rng: np.random.Generator,
    config: VoxelConfig,
    num_attr: int,
) -> tuple[Tensor, Tensor]:
    """One D step: WGAN-GP on real vs G's grids plus the rank loss of D's rank head on real
    pairs (i (P,), j (P,), labels (P, A)), with A = ``num_attr``. Returns the two losses."""
    dev = next(D.parameters()).device
    i_pairs, j_pairs, labels = pairs
    b = config.batch_size
    x = _real(grids, rng.choice(train, size=b), dev)
    with torch.no_grad():
        fake = G(*_draw(b, config.latent_dim, num_attr, dev))
    score_real, _ = D(x)
    score_fake, _ = D(fake)
    loss_d = wgan_critic_loss(score_real, score_fake)
    loss_d = loss_d + gradient_penalty(lambda v: D(v)[0], x, fake, config.gp_weight)
    p = rng.integers(0, len(i_pairs), size=b // 2)
    _, rank = D(torch.cat((_real(grids, i_pairs[p], dev), _real(grids, j_pairs[p], dev))))
    rank_i, rank_j = rank.chunk(2)
    lab = torch.from_numpy(labels[p]).to(dev)
    loss_rank = ranking_loss(rank_i, rank_j, lab) if num_attr else torch.zeros((), device=dev)
    opt_d.zero_grad(set_to_none=True)
    (loss_d + loss_rank).backward()
    opt_d.step()
    return loss_d, loss_rank


def _generator_step(
    G: VoxelGenerator,
    D: VoxelCritic,
    opt_g: torch.optim.Optimizer,
    config: VoxelConfig,
    num_attr: int,
) -> Tensor:
    """One G step: the WGAN loss plus nu times the rank loss of G(z, r1) vs G(z, r2) (one z),
    with D frozen. Returns the loss."""
    dev = next(G.parameters()).device
    b = config.batch_size
    z, r1 = _draw(b // 2, config.latent_dim, num_attr, dev)
    _, r2 = _draw(b // 2, config.latent_dim, num_attr, dev)
    D.requires_grad_(False)
    score, rank = D(G(torch.cat((z, z)), torch.cat((r1, r2))))
    loss_g = wgan_generator_loss(score)
    if num_attr:
        rank_1, rank_2 = rank.chunk(2)
        loss_g = loss_g + config.rank_weight * generator_ranking_loss(rank_1, rank_2, r1, r2)
    opt_g.zero_grad(set_to_none=True)
    loss_g.backward()
    opt_g.step()
    D.requires_grad_(True)
    return loss_g


def train_voxel(
    dataset: Any,
    config: VoxelConfig,
    device: str = "cpu",
    log: Callable[[str], None] | None = None,
) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Train the voxel baseline on a dataset's training meshes and pairs.

    Returns:
        The checkpoint state (G, D, the grid box) and the record (seconds, steps, losses,
        held-out pair accuracy of D's rank head, parameter counts).
    """
    if dataset.structure.kind != "sphere":
        raise BaselineError(
            f"{dataset.path}: the voxel baseline fills closed surfaces, and these meshes "
            "are open (disks); use the linear or atlasnet baseline"
        )
    start = time.perf_counter()
    dev = torch.device(device)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    pairs = training_pairs(dataset, split=0)
    train = np.flatnonzero(dataset.mesh_split == 0)
    verts = np.asarray(dataset.verts)
    lo, hi = grid_box(verts[train], config.margin)
    grids = torch.from_numpy(voxelize_all(verts, dataset.faces, lo, hi, config.resolution))
    voxel_seconds = time.perf_counter() - start
    num_attr = len(dataset.attribute_names)
    G = VoxelGenerator(config.latent_dim, num_attr, config.widths).to(dev)
    D = VoxelCritic(num_attr, config.widths).to(dev)
    opt_g = torch.optim.Adam(G.parameters(), lr=config.lr, betas=config.betas)
    opt_d = torch.optim.Adam(D.parameters(), lr=config.lr, betas=config.betas)
    losses: dict[str, float] = {}
    for step in range(1, config.steps + 1):
        for _ in range(config.critic_steps):
            loss_d, loss_rank = _critic_step(
                G, D, opt_d, grids, train, pairs, rng, config, num_attr
            )
        loss_g = _generator_step(G, D, opt_g, config, num_attr)
        losses = {"d": loss_d.item(), "d_rank": loss_rank.item(), "g": loss_g.item()}
        if log is not None and (step % config.log_every == 0 or step == config.steps):
            rate = (time.perf_counter() - start - voxel_seconds) / step
            log(
                f"voxel step {step}/{config.steps}  D {losses['d']:+.3f}  rank "
                f"{losses['d_rank']:.3f}  G {losses['g']:+.3f}  {rate:.2f} s/step  "
                f"ETA {rate * (config.steps - step) / 60:.1f} min"
            )
    G.eval()
    D.eval()
    record = {
        "train_seconds": time.perf_counter() - start,
        "voxelize_seconds": voxel_seconds,
        "steps": config.steps,
        "final_losses": losses,
        "holdout_pair_accuracy": _holdout_accuracy(dataset, D, grids, dev),
        "parameters": {
            "generator": sum(p.numel() for p in G.parameters()),
            "critic": sum(p.numel() for p in D.parameters()),
        },
        "occupied_fraction": float(grids[train].float().mean()),
    }
    state = {f"generator.{k}": v for k, v in G.state_dict().items()}
    state.update({f"critic.{k}": v for k, v in D.state_dict().items()})
    state["box_lo"] = torch.from_numpy(lo).double()
    state["box_hi"] = torch.from_numpy(hi).double()
    return state, record


@torch.no_grad()
def _holdout_accuracy(dataset: Any, D: VoxelCritic, grids: Tensor, dev: torch.device) -> dict:
    """Held-out pair accuracy of D's rank head, per attribute (NaN without held-out pairs)."""
    try:
        i, j, labels = training_pairs(dataset, split=1)
    except BaselineError:
        return {name: float("nan") for name in dataset.attribute_names}
    scores = torch.cat(
        [D(grids[s : s + 64].to(dev, torch.float32)[:, None])[1] for s in range(0, len(grids), 64)]
    )
    acc = ranking_accuracy(scores[i], scores[j], torch.from_numpy(labels).to(dev))
    return {name: float(a) for name, a in zip(dataset.attribute_names, acc.tolist(), strict=True)}


class VoxelModel(BaselineModel):
    """A loaded voxel baseline; meshes have their own topology (marching cubes)."""

    kind = "voxel"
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
        cfg = voxel_config(config)
        self.latent_dim = cfg.latent_dim
        self.step = cfg.steps
        self.generator = VoxelGenerator(cfg.latent_dim, self.num_attributes, cfg.widths)
        self.generator.load_state_dict(state_part(state, "generator."))
        self.critic = VoxelCritic(self.num_attributes, cfg.widths)
        self.critic.load_state_dict(state_part(state, "critic."))
        self.generator.to(self.device).eval()
        self.critic.to(self.device).eval()
        self.box_lo = state["box_lo"].numpy()
        self.box_hi = state["box_hi"].numpy()
        self.resolution = cfg.resolution

    @torch.no_grad()
    def occupancy(self, z: Tensor, r: Tensor | float | None = None) -> Tensor:
        """G(z, r): (B, R, R, R) occupancy probabilities (one forward pass per code)."""
        z = torch.as_tensor(z, dtype=torch.float32, device=self.device)
        r = self._r(z, r)
        return torch.cat([self.generator(z[b : b + 1], r[b : b + 1]) for b in range(len(z))])[:, 0]

    def mesh_list(
        self, z: Tensor, r: Tensor | float | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        occ = self.occupancy(z, r).cpu().numpy()
        return [occupancy_mesh(o, self.box_lo, self.box_hi) for o in occ]

    @torch.no_grad()
    def rank_meshes(self, meshes: list[tuple[np.ndarray, np.ndarray]]) -> Tensor:
        """D's rank scores (B, A) of closed meshes (voxelised on the model's grid)."""
        grids = np.stack(
            [voxelize(v, f, self.box_lo, self.box_hi, self.resolution) for v, f in meshes]
        )
        x = torch.from_numpy(grids).to(self.device, torch.float32)[:, None]
        return self.critic(x)[1]
