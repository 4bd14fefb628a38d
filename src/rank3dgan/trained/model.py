"""The trained model that generation, editing, the viewer and evaluation use.

model = load_checkpoint("RUN/checkpoint-last.pt")
z = model.sample_latents(4, seed=0)
verts = model.meshes(z, torch.full((4, model.num_attributes), 0.5))  # (4, V, 3) metres
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from rank3dgan.charts.multichart import template_operators
from rank3dgan.charts.normalize import ChartNormalizer
from rank3dgan.charts.structure import ChartStructure
from rank3dgan.geometry.torch_ops import lift_charts, sample_charts, to_torch_sparse
from rank3dgan.models import Critic, Encoder, Generator, LandmarkStructure
from rank3dgan.models.basis import BasisGenerator, LinearBasis
from rank3dgan.models.config import ModelConfig
from rank3dgan.models.latent_start import LatentStart
from rank3dgan.models.latents import draw_latents
from rank3dgan.trained.calibration import SliderCalibration
from rank3dgan.trained.checkpoint import CheckpointFile, read_checkpoint
from rank3dgan.trained.config import (
    TrainConfig,
    TrainingError,
    config_from_dict,
    model_config_from_dict,
)
from rank3dgan.trained.scorer import AttributeScorer


def build_networks(
    model_config: ModelConfig,
    structure: ChartStructure,
    normalizer: ChartNormalizer,
    device: torch.device | str,
    basis: LinearBasis | None = None,
    sampling: Tensor | None = None,
    start: LatentStart | None = None,
) -> tuple[Generator | BasisGenerator, Critic, Encoder]:
    """G, D and E of a run, on ``device`` (G's landmark layer gets the chart structure).

    Args:
        basis: the training set's basis, needed when G's output is "basis".
        sampling: W, sparse (K n^2, V), needed when G's output is "basis".
        start: the fitted start of a basis G with a latent start (None: an unfitted one,
            whose buffers a checkpoint's state dict then replaces).
    """
    g_cfg = model_config.generator
    critic = Critic(model_config.critic).to(device)
    encoder = Encoder(model_config.critic, g_cfg.latent_dim).to(device)
    if g_cfg.output == "basis":
        if basis is None or sampling is None:
            raise TrainingError("a basis generator needs the training set's basis and W")
        norm = normalizer.to(sampling.device)
        generator = BasisGenerator(g_cfg, basis, sampling, norm.normalize, start)
        return generator.to(device), critic, encoder
    landmarks = None
    if g_cfg.landmark_start_epoch is not None:
        landmarks = LandmarkStructure.from_chart_structure(structure, g_cfg.chart_size)
    offset = normalizer.generator_offset if landmarks is not None else None
    if offset is not None:
        offset = offset.cpu()
    generator = Generator(g_cfg, landmarks, normalizer.std.cpu(), offset).to(device)
    return generator, critic, encoder


@dataclass
class TrainedModel:
    """A trained Rank3DGAN model, ready for generation (all methods run without gradients).

    Inputs and outputs are tensors on ``device``; z is (B, latent_dim), r is (B, A) in [-1, 1]
    (attribute_names order), meshes are (B, V, 3) in metres on the template's faces.
    """

    generator: Generator
    """G with exponential-moving-average weights, in eval mode."""
    encoder: Encoder
    """E, in eval mode."""
    critic: Critic
    """D (its rank head scores real or generated meshes), in eval mode."""
    normalizer: ChartNormalizer
    """Chart statistics of the training set."""
    structure: ChartStructure
    """Landmarks and charts."""
    template_verts: np.ndarray
    """(V, 3) float64 template the operators were built on."""
    faces: np.ndarray
    """(F, 3) int64 faces shared by every generated mesh."""
    attribute_names: tuple[str, ...]
    """Names of the A ranked attributes (the columns of r)."""
    chart_size: int
    """n."""
    config: TrainConfig
    """The training configuration."""
    model_config: ModelConfig
    """The network configuration."""
    step: int
    """GAN steps trained."""
    device: torch.device
    """Where the networks and operators live."""
    sampling: Tensor
    """W, sparse (K n^2, V)."""
    lift: Tensor
    """L with cone smoothing (for generated charts), sparse (V, K n^2)."""
    calibration: SliderCalibration | None = None
    """The slider map from the user's r to G's (applied when ``config.calibrate``; None: r
    goes to G as it is)."""
    refine_steps: int = 100
    """Adam steps that refine E's (z, r) of a real mesh by minimising ||G(z, r) - x||^2 over
    the vertices (GAN inversion from E's estimate; 0 keeps E's answer)."""
    scorer: AttributeScorer | None = None
    """Linear rankers of real meshes with the training data's score quantiles (None in
    checkpoints made before scorers existed): with a quantile calibration, r* is a mesh's
    position on the real data's scale (:mod:`rank3dgan.trained.editing`)."""

    @property
    def on_quantile_scale(self) -> bool:
        """Whether the user's r is the real data's quantile scale (scorer + quantile
        calibration), so that encode, edit and transfer use the scorer."""
        cal = self.calibration
        return self.scorer is not None and cal is not None and cal.scale == "quantile"

    def generator_meshes(self, z: Tensor, r_model: Tensor) -> Tensor:
        """Meshes (B, V, 3) of G(z, r) with G's own r (no calibration; keeps gradients)."""
        out = self.generator(z, r_model)
        if out.verts is not None:
            return out.verts
        return lift_charts(self.lift, self.normalizer.denormalize(out.charts))

    @property
    def latent_dim(self) -> int:
        return self.model_config.generator.latent_dim

    @property
    def num_attributes(self) -> int:
        return len(self.attribute_names)

    def sample_latents(self, count: int, seed: int | None = None) -> Tensor:
        """``count`` codes z ~ N(0, I), shape (count, latent_dim); reproducible with a seed."""
        return draw_latents(count, self.latent_dim, seed, self.device)

    def _r(self, z: Tensor, r: Tensor | float | None) -> Tensor:
        """The user's r (any broadcastable form) -> G's r, (B, A)."""
        if r is None:
            r = 0.0
        r = torch.as_tensor(r, dtype=z.dtype, device=self.device)
        r = r.expand(z.shape[0], self.num_attributes) if r.dim() < 2 else r
        return r if self.calibration is None else self.calibration.to_model(r)

    @torch.no_grad()
    def generate_both(self, z: Tensor, r: Tensor | float | None = None) -> tuple[Tensor, Tensor]:
        """Charts (B, K, 3, n, n) and meshes (B, V, 3) of G(z, r), both in metres.

        The meshes are G's own vertices when it makes them (basis output); otherwise the
        charts through the cone-smoothed lift.
        """
        z = z.to(self.device)
        out = self.generator(z, self._r(z, r))
        charts = self.normalizer.denormalize(out.charts)
        verts = out.verts if out.verts is not None else lift_charts(self.lift, charts)
        return charts, verts

    @torch.no_grad()
    def generate(self, z: Tensor, r: Tensor | float | None = None) -> Tensor:
        """Charts of G(z, r) in metres, shape (B, K, 3, n, n).

        Args:
            z: (B, latent_dim).
            r: (B, A), or one number for every sample and attribute (None: 0).
        """
        z = z.to(self.device)
        out = self.generator(z, self._r(z, r))
        return self.normalizer.denormalize(out.charts)

    @torch.no_grad()
    def meshes(self, z: Tensor, r: Tensor | float | None = None) -> Tensor:
        """Vertices of G(z, r), shape (B, V, 3), metres (see :meth:`generate_both`)."""
        return self.generate_both(z, r)[1]

    @torch.no_grad()
    def charts(self, verts: Tensor) -> Tensor:
        """Normalised charts (B, K, 3, n, n) of meshes (B, V, 3)."""
        verts = torch.as_tensor(verts, dtype=torch.float32, device=self.device)
        if verts.dim() == 2:
            verts = verts[None]
        return self.normalizer.normalize(sample_charts(self.sampling, verts, self.chart_size))

    @torch.no_grad()
    def encode(self, verts: Tensor, refine_steps: int | None = None) -> tuple[Tensor, Tensor]:
        """(z, r) of meshes in correspondence with the template: (B, V, 3) -> z (B, latent_dim),
        r (B, A) on the user's scale (not clipped).

        E gives the first estimate; ``refine_steps`` (default: the field) Adam steps then
        minimise the mean squared vertex error of G(z, r) against the mesh. On the quantile
        scale (:attr:`on_quantile_scale`), r is the mesh's position on the real data's scale
        (the scorer's) and only z is refined, with G's r held there.
        """
        verts = torch.as_tensor(verts, dtype=torch.float32, device=self.device)
        if verts.dim() == 2:
            verts = verts[None]
        z, r = self.encoder(self.charts(verts))
        steps = self.refine_steps if refine_steps is None else refine_steps
        if self.on_quantile_scale:
            from rank3dgan.trained.editing import fit_latent

            r_user = self.scorer.position(verts).float()
            if steps > 0:
                z = fit_latent(self, verts, z, self.calibration.to_model(r_user), steps)
            return z, r_user
        if steps > 0:
            z, r = self._refine(verts, z, r, steps)
        return z, (r if self.calibration is None else self.calibration.to_user(r))

    def _refine(
        self, verts: Tensor, z: Tensor, r: Tensor, steps: int, fit_r: bool = True
    ) -> tuple[Tensor, Tensor]:
        """Adam on (z, r) (G's own r) for ||G(z, r) - verts||^2, G frozen; on z alone, with
        r held, when not ``fit_r``."""
        z, r = z.clone().requires_grad_(True), r.clone().requires_grad_(fit_r)
        opt = torch.optim.Adam([z, r] if fit_r else [z], lr=0.05)
        with torch.enable_grad():
            for _ in range(steps):
                mesh = self.generator_meshes(z, r)
                # A weak Gaussian prior keeps z where G was trained.
                loss = ((mesh - verts) ** 2).sum(-1).mean() + 1e-6 * (z**2).mean()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
        return z.detach(), r.detach()

    @torch.no_grad()
    def rank(self, verts: Tensor) -> Tensor:
        """The critic's rank scores of meshes (B, V, 3), shape (B, A) (higher = more)."""
        return self.critic(self.charts(verts)).rank

    @torch.no_grad()
    def reconstruct(self, verts: Tensor) -> Tensor:
        """G(E(x)) of meshes (B, V, 3) -> (B, V, 3) metres."""
        return self.meshes(*self.encode(verts))


def load_checkpoint(
    path: str | os.PathLike | CheckpointFile,
    device: str | torch.device = "cpu",
    calibrated: bool = True,
) -> TrainedModel:
    """Load ``RUN/checkpoint-last.pt`` (or any checkpoint, or a
    :class:`~rank3dgan.trained.checkpoint.CheckpointFile` already read) into a
    :class:`TrainedModel`.

    ``calibrated=False`` ignores a stored slider calibration (r goes to G as it is).

    Rebuilds W and L from the stored template (about 1 s for the lite body, 3 s for the
    12k-vertex body).

    Raises:
        TrainingError: missing, unreadable or foreign file.
    """
    device = torch.device(device)
    state = read_checkpoint(path, "cpu")
    config = config_from_dict(state["config"])
    model_config = model_config_from_dict(state["model_config"])
    structure = ChartStructure.from_json(state["structure"])
    normalizer = ChartNormalizer.from_state(state["normalizer"])
    template = state["template_verts"].numpy()
    faces = state["faces"].numpy()
    n = int(state["chart_size"])
    ops = template_operators(template, faces, structure, n)
    sampling = to_torch_sparse(ops.sampling, device)
    basis = LinearBasis.from_state(state["basis"]) if state.get("basis") is not None else None
    generator, critic, encoder = build_networks(
        model_config, structure, normalizer, device, basis, sampling
    )
    generator.load_state_dict(state["generator_ema"])
    critic.load_state_dict(state["critic"])
    encoder.load_state_dict(state["encoder"])
    generator.set_epoch(int(state["epoch"]))
    if state.get("coefficient_offset") is not None:  # re-centred after training
        generator.coefficient_offset.copy_(state["coefficient_offset"].to(device))
    for net in (generator, critic, encoder):
        net.eval().requires_grad_(False)
    calibration = None
    if calibrated and config.calibrate and state.get("calibration") is not None:
        calibration = SliderCalibration.from_state(state["calibration"])
    scorer = None
    if state.get("scorer") is not None:
        scorer = AttributeScorer.from_state(state["scorer"]).to(device)
    return TrainedModel(
        scorer=scorer,
        generator=generator,
        encoder=encoder,
        critic=critic,
        normalizer=normalizer.to(device),
        structure=structure,
        template_verts=template,
        faces=faces,
        attribute_names=tuple(state["attribute_names"]),
        chart_size=n,
        config=config,
        model_config=model_config,
        step=int(state["step"]),
        device=device,
        sampling=sampling,
        lift=to_torch_sparse(ops.lift_generated, device),
        calibration=calibration,
    )
