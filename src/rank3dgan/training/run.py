"""One training run's state and how it is set up: steps 1 to 3 of :mod:`rank3dgan.training.loop`.

1. :func:`resolve` the config against the dataset (what ``--dry-run`` prints);
   :func:`open_run` checks the batch sizes, writes ``RUN/config.json`` first and reads the
   checkpoint on ``--resume``;
2. :func:`build_run`: charts from the dataset's vertices through W on the device, the
   normalisation, the basis and the latent start (fitted, or restored);
3. then G, D, E (and the coefficient critic D_c when it is on), the EMA of G, the optimizers
   and the RNG, everything restored on ``--resume``, in one :class:`Run`.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from rank3dgan.atomic import atomic_path
from rank3dgan.charts.normalize import ChartNormalizer
from rank3dgan.data.dataset import load_dataset
from rank3dgan.models.basis import LinearBasis
from rank3dgan.models.coefficient_critic import CoefficientCritic
from rank3dgan.trained.calibration import SliderCalibration
from rank3dgan.trained.checkpoint import LAST, read_checkpoint
from rank3dgan.trained.config import (
    TrainConfig,
    TrainingError,
    apply_overrides,
    config_to_dict,
    model_config_from_dict,
)
from rank3dgan.trained.model import build_networks
from rank3dgan.trained.scorer import AttributeScorer
from rank3dgan.training import distributed
from rank3dgan.training.config import get_preset
from rank3dgan.training.data import ChartData
from rank3dgan.training.resume import check_resumable, set_rng, truncate_log
from rank3dgan.training.slider import dataset_scorer
from rank3dgan.training.start import fit_latent_start
from rank3dgan.training.steps import StepContext

Optimizer = torch.optim.Optimizer


def resolve(
    preset: str | TrainConfig,
    data_dir: str | Path | None,
    steps: int | None = None,
    overrides: dict[str, Any] | None = None,
) -> tuple[TrainConfig, dict[str, Any], Any]:
    """The run's config and its resolved description (what ``--dry-run`` prints).

    Returns:
        ``(config, resolved, dataset)``; dataset is None when ``data_dir`` is None.

    Raises:
        TrainingError: unknown preset or field, missing attribute, bad chart size or widths.
    """
    config = get_preset(preset) if isinstance(preset, str) else preset
    config = apply_overrides(config, overrides)
    if steps is not None:
        config = dataclasses.replace(config, steps=int(steps))
    resolved: dict[str, Any] = {
        "preset": preset if isinstance(preset, str) else None,
        "config": config_to_dict(config),
    }
    if data_dir is None:
        return config, resolved, None
    dataset = load_dataset(data_dir)
    notes: list[str] = []
    config, attributes = _resolve_attributes(config, preset, overrides, dataset, notes)
    n = config.chart_size or dataset.chart_size
    if n < 4 or n & (n - 1):
        raise TrainingError(
            f"chart size {n} (from {'the config' if config.chart_size else dataset.path}) is "
            "not a power of two; pass --set chart_size=32 (or 64, 128)"
        )
    structure = dataset.structure
    train_meshes = int((dataset.mesh_split == 0).sum())
    config = _resolve_basis_size(config, train_meshes, notes)
    resolved["config"] = config_to_dict(config)
    model = config.model(structure.n_charts, n, structure.kind, len(attributes))
    steps_per_epoch = max(1, train_meshes // config.batch_size)
    total = config.steps if config.steps is not None else config.epochs * steps_per_epoch
    resolved.update(
        attributes=list(attributes),
        chart_size=n,
        model_config=dataclasses.asdict(model),
        dataset={
            "path": str(dataset.path),
            "source": dataset.meta.get("source"),
            "content_hash": dataset.meta["content_hash"],
            "meshes": len(dataset),
            "train_meshes": train_meshes,
            "charts": structure.n_charts,
            "vertices": int(dataset.verts.shape[1]),
        },
        steps_per_epoch=steps_per_epoch,
        total_steps=int(total),
        notes=notes,
    )
    return config, resolved, dataset


def _resolve_attributes(
    config: TrainConfig,
    preset: str | TrainConfig,
    overrides: dict[str, Any] | None,
    dataset: Any,
    notes: list[str],
) -> tuple[TrainConfig, tuple[str, ...]]:
    """The attributes the run ranks (and the config naming them), a note when they changed."""
    names = dataset.attribute_names
    attributes = names if config.attributes is None else config.attributes
    missing = [a for a in attributes if a not in names]
    chosen = "attributes" in (overrides or {}) or not isinstance(preset, str)
    if missing and not chosen and names:
        # A preset names the attributes it was tuned on; on a dataset that ranks others (an
        # attribute from `rank3dgan pairs add`, a folder's CSV), it trains those instead.
        notes.append(
            f"the preset ranks {list(attributes)}, which {dataset.path} lacks; ranking its "
            f"attributes {list(names)} instead (--set attributes=... to choose)"
        )
        attributes, missing = names, []
        config = dataclasses.replace(config, attributes=tuple(names))
    if missing:
        raise TrainingError(
            f"{dataset.path}: dataset has attributes {list(names)}, not {missing}; prepare one "
            f"with `rank3dgan prepare ... --attributes {' '.join(attributes)}` or pass "
            f"--set attributes={','.join(names) or 'none'}"
        )
    return config, tuple(attributes)


def _resolve_basis_size(config: TrainConfig, train_meshes: int, notes: list[str]) -> TrainConfig:
    """``config`` with a basis no larger than the training meshes span (a note when cut)."""
    if config.basis_size is None or config.basis_size <= train_meshes - 1:
        return config
    size = max(1, train_meshes - 1)
    notes.append(
        f"generator_output {config.generator_output} needs a basis of {config.basis_size} "
        f"directions, more than {train_meshes} training meshes span; using {size}"
    )
    return dataclasses.replace(config, generator_output=f"basis:{size}")


def open_run(
    run_dir: Path,
    config: TrainConfig,
    resolved: dict[str, Any],
    proc: distributed.Process,
    resume: bool,
) -> dict[str, Any] | None:
    """Check the batch sizes against the processes, read ``RUN/checkpoint-last.pt`` on
    ``resume`` and (main process) write ``RUN/config.json``, dropping the log records after
    the checkpoint.

    Returns:
        The checkpoint's state to resume from, or None for a fresh run.

    Raises:
        TrainingError: a batch size the processes do not divide, a checkpoint there without
            ``resume``, or one the resolved config cannot resume.
    """
    world = proc.world_size
    for name in ("batch_size", "pair_batch_size"):
        if getattr(config, name) % world:
            raise TrainingError(f"{name} {getattr(config, name)} is not divisible by {world}")
    ckpt_path = run_dir / LAST
    state = None
    if ckpt_path.exists():
        if not resume:
            raise TrainingError(
                f"{ckpt_path} exists; pass --resume to continue it or choose another --out"
            )
        state = read_checkpoint(ckpt_path, "cpu")
        check_resumable(state, resolved, ckpt_path)
    if proc.main:
        run_dir.mkdir(parents=True, exist_ok=True)
        for stale in run_dir.glob(f".{LAST}.*"):  # temp file of a save that was killed
            stale.unlink(missing_ok=True)
        with atomic_path(run_dir / "config.json") as tmp:
            tmp.write_text(json.dumps(resolved, indent=2) + "\n")
        if state is not None:
            truncate_log(run_dir / "log.jsonl", int(state["step"]), int(state["encoder_step"]))
    distributed.barrier(proc)
    return state


@dataclass
class Run:
    """Everything the phases of one training run read and change (made by :func:`build_run`).

    The networks are named as the checkpoint names their state dicts; the loop calls them
    G, G_ema, D, E and D_c, as the paper does.
    """

    config: TrainConfig
    resolved: dict[str, Any]
    """What ``--dry-run`` prints and ``RUN/config.json`` holds (:func:`resolve`)."""
    dataset: Any
    """The ``rank3dgan.data.Dataset``."""
    proc: distributed.Process
    run_dir: Path
    data: ChartData
    normalizer: ChartNormalizer
    """The chart normalisation on the CPU (as stored); ``ctx.norm`` is its copy on the device."""
    basis: LinearBasis | None
    generator: torch.nn.Module
    generator_ema: torch.nn.Module
    critic: torch.nn.Module
    encoder: torch.nn.Module
    optim_generator: Optimizer
    optim_critic: Optimizer
    optim_encoder: Optimizer
    gen: torch.Generator
    """Seeds batches, z, r and the gradient penalty (the GAN phase)."""
    gen_enc: torch.Generator
    """Seeds the encoder phase."""
    ctx: StepContext
    fixed_z: torch.Tensor
    """(sample_count, latent_dim) codes of the sweeps rendered along the way."""
    coefficient_critic: CoefficientCritic | None = None
    optim_coefficient_critic: Optimizer | None = None
    step: int = 0
    """GAN steps done."""
    encoder_step: int = 0
    """Encoder steps done."""
    calibration: SliderCalibration | None = None
    calibration_record: dict[str, Any] | None = None
    scorer: AttributeScorer | None = None
    offset: torch.Tensor | None = None
    """G's re-centring offset of the basis coefficients (``recentre``), once fitted."""
    offset_record: dict[str, Any] | None = None

    @property
    def attributes(self) -> tuple[str, ...]:
        return tuple(self.resolved["attributes"])

    @property
    def num_attributes(self) -> int:
        return len(self.resolved["attributes"])

    @property
    def latent_dim(self) -> int:
        return self.resolved["model_config"]["generator"]["latent_dim"]

    @property
    def total_steps(self) -> int:
        return self.resolved["total_steps"]

    @property
    def steps_per_epoch(self) -> int:
        return self.resolved["steps_per_epoch"]

    @property
    def device(self) -> torch.device:
        return self.proc.device

    @property
    def checkpoint_path(self) -> Path:
        return self.run_dir / LAST


def build_run(
    config: TrainConfig,
    resolved: dict[str, Any],
    dataset: Any,
    proc: distributed.Process,
    run_dir: Path,
    state: dict[str, Any] | None,
) -> Run:
    """Steps 2 and 3 of the loop: the data on the device and every network, optimizer and
    RNG of the run, fitted afresh or restored from ``state`` (a checkpoint being resumed).

    The order is the run's: what draws from torch's global RNG (the latent start, the weights'
    initialisation, the landmark layer's fixed chart) draws in the same order on
    every run and every process.
    """
    dev = proc.device
    attributes = tuple(resolved["attributes"])
    num_attr = len(attributes)
    data = ChartData(dataset, attributes, resolved["chart_size"], dev)
    normalizer = _normalizer(config, data, state)
    basis = _basis(config, data, dataset, state)
    # The real meshes' scorer, fitted once: the quantile loss and a conditional start read it.
    real_scorer = None
    if num_attr and (config.quantile_weight > 0 or config.latent_start.startswith("conditional")):
        real_scorer = dataset_scorer(dataset, attributes)
    start = None
    if state is None:
        start = fit_latent_start(config, basis, data, attributes, real_scorer)
    slider = _stored_slider(state)

    torch.manual_seed(config.seed)  # same initial weights in every process
    model_cfg = model_config_from_dict(resolved["model_config"])
    G, D, E = build_networks(
        model_cfg, dataset.structure, normalizer, dev, basis, data.sampling, start
    )
    G_ema = copy.deepcopy(G).eval().requires_grad_(False)
    opt_g = torch.optim.Adam(G.parameters(), lr=config.lr_generator, betas=config.betas)
    opt_d = torch.optim.Adam(D.parameters(), lr=config.lr_critic, betas=config.betas)
    opt_e = torch.optim.Adam(E.parameters(), lr=config.encoder_lr, betas=config.betas)
    torch.manual_seed(config.seed * 1000 + proc.rank)  # landmark layer's random fixed chart
    gen = torch.Generator().manual_seed(config.seed * 1000 + proc.rank)  # batches, z, r, GP
    gen_enc = torch.Generator().manual_seed(config.seed * 1000 + proc.rank + 500)  # encoder
    run = Run(
        config, resolved, dataset, proc, run_dir, data, normalizer, basis,
        G, G_ema, D, E, opt_g, opt_d, opt_e, gen, gen_enc,
        ctx=_step_context(config, data, normalizer, proc, gen, model_cfg.generator.latent_dim,
                          num_attr, real_scorer),
        fixed_z=torch.randn(
            config.sample_count, model_cfg.generator.latent_dim,
            generator=torch.Generator().manual_seed(config.seed + 1),
        ).to(dev),
        **slider,
    )  # fmt: skip
    if state is not None:
        _restore_networks(run, state)
    if run.step < run.total_steps:  # the GAN goes on: the slider is recalibrated, the encoder
        run.calibration = run.calibration_record = run.scorer = None  # retrained
        run.offset = run.offset_record = None
        run.encoder_step = 0
    if run.offset is not None:
        G_ema.coefficient_offset.copy_(run.offset.to(dev))
    if config.coefficient_critic_weight > 0:
        _build_coefficient_critic(run, state)
    return run


def _normalizer(config: TrainConfig, data: ChartData, state: dict | None) -> ChartNormalizer:
    if state is not None:
        return ChartNormalizer.from_state(state["normalizer"])
    target = config.residual_std if config.normalization == "residual" else 1.0
    return ChartNormalizer.fit_meshes(
        data.sampling, data.verts, data.train_meshes, data.chart_size, config.normalization,
        target_std=target,
    )  # fmt: skip


def _basis(
    config: TrainConfig, data: ChartData, dataset: Any, state: dict | None
) -> LinearBasis | None:
    if config.basis_size is None:
        return None
    if state is not None and state.get("basis") is not None:
        return LinearBasis.from_state(state["basis"])
    try:
        return LinearBasis.fit(data.verts[data.train_meshes], config.basis_size)
    except ValueError as exc:
        raise TrainingError(f"{dataset.path}: {exc}") from None


def _stored_slider(state: dict | None) -> dict[str, Any]:
    """The calibration, scorer and re-centring a checkpoint holds, as :class:`Run` fields."""
    if state is None:
        return {}
    stored: dict[str, Any] = {
        "offset": state.get("coefficient_offset"),
        "offset_record": state.get("coefficient_offset_record"),
    }
    if state.get("calibration") is not None:
        stored["calibration"] = SliderCalibration.from_state(state["calibration"])
        stored["calibration_record"] = state.get("calibration_record")
    if state.get("scorer") is not None:
        stored["scorer"] = AttributeScorer.from_state(state["scorer"])
    return stored


def _step_context(
    config: TrainConfig,
    data: ChartData,
    normalizer: ChartNormalizer,
    proc: distributed.Process,
    gen: torch.Generator,
    latent_dim: int,
    num_attr: int,
    real_scorer: AttributeScorer | None,
) -> StepContext:
    dev, world = proc.device, proc.world_size
    b_local = config.batch_size // world
    p_local = config.pair_batch_size // world if num_attr else 0
    ctx = StepContext(
        config, data, normalizer.to(dev), dev, proc, gen, _drawer(latent_dim, num_attr, dev),
        b_local, p_local, num_attr,
    )  # fmt: skip
    if config.quantile_weight > 0 and num_attr:
        ctx.scorer = real_scorer.to(dev)
    return ctx


def _drawer(
    latent_dim: int, num_attr: int, dev: torch.device
) -> Callable[[int, torch.Generator], tuple[torch.Tensor, torch.Tensor]]:
    """``draw(count, g)``: z ~ N(0, I) (count, latent_dim) and r ~ U(-1, 1) (count, A)."""

    def draw(count: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        z = torch.randn(count, latent_dim, generator=g)
        r = torch.rand(count, num_attr, generator=g) * 2 - 1
        return z.to(dev), r.to(dev)

    return draw


def _restore_networks(run: Run, state: dict[str, Any]) -> None:
    """Load G, G_ema, D, E, their optimizers, the step counters and the RNG from ``state``."""
    for net, key in ((run.generator, "generator"), (run.generator_ema, "generator_ema"),
                     (run.critic, "critic"), (run.encoder, "encoder")):  # fmt: skip
        net.load_state_dict(state[key])
    run.optim_generator.load_state_dict(state["optim_generator"])
    run.optim_critic.load_state_dict(state["optim_critic"])
    run.optim_encoder.load_state_dict(state["optim_encoder"])
    run.step, run.encoder_step = int(state["step"]), int(state["encoder_step"])
    rng, proc = state["rng"], run.proc
    if len(rng) == proc.world_size:
        set_rng(rng[proc.rank], run.gen, run.gen_enc, proc.device)
    elif proc.main:
        print(f"note: checkpoint had {len(rng)} processes, now {proc.world_size}; RNG reseeded")


def _build_coefficient_critic(run: Run, state: dict[str, Any] | None) -> None:
    """D_c on the basis coefficients, with minibatch std, and its optimizer (at lr_critic)."""
    config, ctx, basis, dev = run.config, run.ctx, run.basis, run.device
    with torch.no_grad():  # (N, K): every dataset mesh, indexed like data.verts
        ctx.real_coefficients = basis.coefficients(run.data.verts).to(dev)
    with torch.random.fork_rng(devices=[]):  # its own seed; the run's RNG goes on as before
        torch.manual_seed(config.seed + 7)
        # Metric coefficients: scaled by the basis stds (unit RMS), so a direction weighs what
        # it moves the mesh.
        scale = basis.std / basis.std.square().mean().sqrt()
        critic = CoefficientCritic(
            basis.size, run.num_attributes, config.mlp_widths, minibatch_std=True,
            input_scale=scale,
        ).to(dev)  # fmt: skip
    optim = torch.optim.Adam(critic.parameters(), lr=config.lr_critic, betas=config.betas)
    if state is not None and state.get("coefficient_critic") is not None:
        critic.load_state_dict(state["coefficient_critic"])
        optim.load_state_dict(state["optim_coefficient_critic"])
    run.coefficient_critic, run.optim_coefficient_critic = critic, optim
