"""The Rank3DGAN training loop (paper §3; DESIGN.md §5). Reads top to bottom:

1. resolve the config against the dataset; write ``RUN/config.json`` first;
2. charts from the dataset's vertices through W on the device; fit the normalisation;
3. build G, D, E (and the coefficient critic D_c when it is on), the EMA of G and the
   optimizers; restore everything on ``--resume``;
4. GAN phase, per step: every ``chart_critic_every`` steps n_critic chart-critic steps
   L_D = mean D(G(z, r)) - mean D(x) + lambda GP + L_rank(real pairs, fresh every batch);
   ``coefficient_critic_steps`` steps of D_c on the basis coefficients; then one generator
   step L_G = -mean D(G(z, r)) + nu L_rank(G pairs, 1[r1 > r2]) (+ D_c's terms and the
   least-change penalty);
5. encoder phase: ||G(E(x)) - x||^2 on real charts (+ ||E(G(z, r)) - (z, r)||^2), G frozen;
6. logs, evaluations, sample renders and atomic checkpoints along the way and at the end.

The arithmetic of each step is in :mod:`rank3dgan.training.steps`; resuming (RNG states, the
fields a resumed run may change) in :mod:`rank3dgan.training.resume`.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import torch

from rank3dgan.atomic import atomic_path
from rank3dgan.charts.normalize import ChartNormalizer
from rank3dgan.data.dataset import load_dataset
from rank3dgan.models.basis import LinearBasis
from rank3dgan.models.coefficient_critic import CoefficientCritic
from rank3dgan.models.losses import ranking_accuracy
from rank3dgan.trained.calibration import SliderCalibration
from rank3dgan.trained.checkpoint import LAST, read_checkpoint, save_checkpoint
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
from rank3dgan.training.decoder import train_decoder
from rank3dgan.training.monitor import RunLog, render_sweep, sweep_metrics
from rank3dgan.training.recentre import fit_offset
from rank3dgan.training.resume import (  # noqa: F401  (check_resumable: old import path)
    RESUMABLE,
    check_resumable,
    get_rng,
    set_rng,
    truncate_log,
)
from rank3dgan.training.slider import dataset_scorer, fit_slider, real_rank_scores
from rank3dgan.training.start import fit_latent_start
from rank3dgan.training.steps import (
    StepContext,
    chart_critic_step,
    coefficient_critic_step,
    critic_inputs,
    generated_meshes,
    generator_step,
    rank_ramp,
    update_ema,
)
from rank3dgan.training.steps import encoder_step as encoder_step_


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
    names = dataset.attribute_names
    attributes = names if config.attributes is None else config.attributes
    missing = [a for a in attributes if a not in names]
    notes = []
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
        resolved["config"] = config_to_dict(config)
    if missing:
        raise TrainingError(
            f"{dataset.path}: dataset has attributes {list(names)}, not {missing}; prepare one "
            f"with `rank3dgan prepare ... --attributes {' '.join(attributes)}` or pass "
            f"--set attributes={','.join(names) or 'none'}"
        )
    n = config.chart_size or dataset.chart_size
    if n < 4 or n & (n - 1):
        raise TrainingError(
            f"chart size {n} (from {'the config' if config.chart_size else dataset.path}) is "
            "not a power of two; pass --set chart_size=32 (or 64, 128)"
        )
    structure = dataset.structure
    train_meshes = int((dataset.mesh_split == 0).sum())
    if config.basis_size is not None and config.basis_size > train_meshes - 1:
        # A basis cannot have more directions than the training meshes span.
        size = max(1, train_meshes - 1)
        notes.append(
            f"generator_output {config.generator_output} needs a basis of {config.basis_size} "
            f"directions, more than {train_meshes} training meshes span; using {size}"
        )
        if config.code_size:
            config = dataclasses.replace(
                config,
                decoder_basis_size=size,
                generator_output=f"decoder:{min(config.code_size, size)}",
            )
        else:
            config = dataclasses.replace(config, generator_output=f"basis:{size}")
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


def train(
    preset: str | TrainConfig,
    data_dir: str | Path | None,
    out_dir: str | Path,
    steps: int | None = None,
    device: str = "cpu",
    resume: bool = False,
    overrides: dict[str, Any] | None = None,
    dry_run: bool = False,
    progress: bool | None = None,
) -> Path:
    """Train a Rank3DGAN model (the ``rank3dgan train`` subcommand).

    Args:
        preset: a name in ``TRAIN_PRESETS`` or a TrainConfig.
        data_dir: dataset directory (`rank3dgan prepare`); may be None with ``dry_run``.
        out_dir: run directory (config.json, log.jsonl, tensorboard/, samples/, checkpoints).
        steps: GAN steps (overrides the config's steps/epochs).
        device: "cpu" or "cuda" (under torchrun each process takes cuda:LOCAL_RANK).
        resume: continue from ``out_dir/checkpoint-last.pt`` (RNG states, optimizers, step);
            starts afresh when there is none.
        overrides: config fields to replace, e.g. ``{"batch_size": 8}``.
        dry_run: print the resolved config as JSON and return without training.
        progress: force the progress bar on or off (default: on when stderr is a terminal).

    Returns:
        The path of the last checkpoint (``out_dir`` with ``dry_run``).

    Raises:
        TrainingError: bad preset, field, dataset, chart size, device, or a resume mismatch.
    """
    # -- 1. config ----------------------------------------------------------------------------
    config, resolved, dataset = resolve(preset, data_dir, steps, overrides)
    run_dir = Path(out_dir)
    if dry_run:
        print(json.dumps(resolved, indent=2))
        return run_dir
    if dataset is None:
        raise TrainingError("give the dataset directory (--data DIR)")
    for note in resolved["notes"]:
        print(f"note: {note}")
    proc = distributed.setup(device)
    dev = proc.device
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

    # -- 2. data ------------------------------------------------------------------------------
    attributes = tuple(resolved["attributes"])
    num_attr = len(attributes)
    n = resolved["chart_size"]
    data = ChartData(dataset, attributes, n, dev)
    if state is not None:
        normalizer = ChartNormalizer.from_state(state["normalizer"])
    else:
        target = config.residual_std if config.normalization == "residual" else 1.0
        normalizer = ChartNormalizer.fit(
            data.raw_train(), config.normalization, config.global_scale, target_std=target
        )
    norm = normalizer.to(dev)
    basis = None
    if config.basis_size is not None:
        if state is not None and state.get("basis") is not None:
            basis = LinearBasis.from_state(state["basis"])
        else:
            try:
                basis = LinearBasis.fit(data.verts[data.train_meshes], config.basis_size)
            except ValueError as exc:
                raise TrainingError(f"{dataset.path}: {exc}") from None
    autoencoder, decoder_fit = None, state.get("decoder_fit") if state is not None else None
    if config.code_size and state is None:  # on resume G's state dict holds the decoder
        autoencoder, decoder_fit = train_decoder(config, basis, data, dev, proc.main)
    # The real meshes' scorer, fitted once: the quantile loss and a conditional start read it.
    real_scorer = None
    if num_attr and (config.quantile_weight > 0 or config.latent_start.startswith("conditional")):
        real_scorer = dataset_scorer(dataset, attributes)
    start = None
    if state is None:
        start = fit_latent_start(config, basis, data, autoencoder, attributes, real_scorer)
    calibration = calibration_record = scorer = None
    if state is not None and state.get("calibration") is not None:
        calibration = SliderCalibration.from_state(state["calibration"])
        calibration_record = state.get("calibration_record")
    if state is not None and state.get("scorer") is not None:
        scorer = AttributeScorer.from_state(state["scorer"])
    offset = state.get("coefficient_offset") if state is not None else None
    offset_record = state.get("coefficient_offset_record") if state is not None else None

    # -- 3. models, optimizers, RNG -----------------------------------------------------------
    torch.manual_seed(config.seed)  # same initial weights in every process
    model_cfg = model_config_from_dict(resolved["model_config"])
    G, D, E = build_networks(
        model_cfg, dataset.structure, normalizer, dev, basis, data.sampling, autoencoder, start
    )
    G_ema = copy.deepcopy(G).eval().requires_grad_(False)
    opt_g = torch.optim.Adam(G.parameters(), lr=config.lr_generator, betas=config.betas)
    opt_d = torch.optim.Adam(D.parameters(), lr=config.lr_critic, betas=config.betas)
    opt_e = torch.optim.Adam(E.parameters(), lr=config.encoder_lr, betas=config.betas)
    torch.manual_seed(config.seed * 1000 + proc.rank)  # landmark layer's random fixed chart
    gen = torch.Generator().manual_seed(config.seed * 1000 + proc.rank)  # batches, z, r, GP
    gen_enc = torch.Generator().manual_seed(config.seed * 1000 + proc.rank + 500)  # encoder
    step = encoder_step = 0
    if state is not None:
        for net, key in ((G, "generator"), (G_ema, "generator_ema"), (D, "critic"),
                         (E, "encoder")):  # fmt: skip
            net.load_state_dict(state[key])
        opt_g.load_state_dict(state["optim_generator"])
        opt_d.load_state_dict(state["optim_critic"])
        opt_e.load_state_dict(state["optim_encoder"])
        step, encoder_step = int(state["step"]), int(state["encoder_step"])
        rng = state["rng"]
        if len(rng) == world:
            set_rng(rng[proc.rank], gen, gen_enc, dev)
        elif proc.main:
            print(f"note: checkpoint had {len(rng)} processes, now {world}; RNG reseeded")
    total = resolved["total_steps"]
    steps_per_epoch = resolved["steps_per_epoch"]
    if step < total:  # the GAN goes on: the slider is recalibrated, the encoder retrained
        calibration = calibration_record = scorer = offset = offset_record = None
        encoder_step = 0
    if offset is not None:
        G_ema.coefficient_offset.copy_(offset.to(dev))
    b_local = config.batch_size // world
    p_local = config.pair_batch_size // world if num_attr else 0

    def draw(count: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        z = torch.randn(count, model_cfg.generator.latent_dim, generator=g)
        r = torch.rand(count, num_attr, generator=g) * 2 - 1
        return z.to(dev), r.to(dev)

    ctx = StepContext(config, data, norm, dev, proc, gen, draw, b_local, p_local, num_attr)
    if config.quantile_weight > 0 and num_attr:
        ctx.scorer = real_scorer.to(dev)
    Dc = opt_c = None
    if config.coefficient_critic_weight > 0:
        width = basis.size
        with torch.no_grad():  # (N, K): every dataset mesh, indexed like data.verts
            ctx.real_coefficients = basis.coefficients(data.verts).to(dev)
            if config.coefficient_critic_input == "code":  # the frozen decoder's codes
                ctx.coefficient_view = G.decoder.encode
                ctx.real_coefficients = G.decoder.encode(ctx.real_coefficients)
                width = config.code_size
        with torch.random.fork_rng(devices=[]):  # its own seed; the run's RNG goes on as before
            torch.manual_seed(config.seed + 7)
            scale = None
            if config.coefficient_critic_input == "metric":
                scale = basis.std / basis.std.square().mean().sqrt()
            Dc = CoefficientCritic(
                width, num_attr, config.coefficient_critic_widths, config.minibatch_std, scale
            ).to(dev)
        opt_c = torch.optim.Adam(Dc.parameters(), lr=config.coefficient_critic_lr,
                                 betas=config.betas)  # fmt: skip
        if state is not None and state.get("coefficient_critic") is not None:
            Dc.load_state_dict(state["coefficient_critic"])
            opt_c.load_state_dict(state["optim_coefficient_critic"])

    def checkpoint(path: Path = ckpt_path) -> None:
        rngs = distributed.gather_objects(get_rng(gen, gen_enc, dev), proc)
        if not proc.main:
            return
        save_checkpoint(
            {
                "resolved": resolved,
                "config": resolved["config"],
                "model_config": resolved["model_config"],
                "step": step,
                "epoch": step // steps_per_epoch,
                "encoder_step": encoder_step,
                "generator": G.state_dict(),
                "generator_ema": G_ema.state_dict(),
                "critic": D.state_dict(),
                "encoder": E.state_dict(),
                "optim_generator": opt_g.state_dict(),
                "optim_critic": opt_d.state_dict(),
                "optim_encoder": opt_e.state_dict(),
                "coefficient_critic": Dc.state_dict() if Dc is not None else None,
                "optim_coefficient_critic": opt_c.state_dict() if opt_c is not None else None,
                "rng": rngs,
                "structure": dataset.structure.to_json(),
                "template_verts": torch.from_numpy(dataset.template_verts.copy()),
                "faces": torch.from_numpy(dataset.faces.copy()),
                "chart_size": n,
                "attribute_names": list(attributes),
                "normalizer": normalizer.state(),
                "basis": basis.state() if basis is not None else None,
                "decoder_fit": decoder_fit,
                "calibration": calibration.state() if calibration is not None else None,
                "calibration_record": calibration_record,
                "scorer": scorer.state() if scorer is not None else None,
                "coefficient_offset": offset.cpu() if offset is not None else None,
                "coefficient_offset_record": offset_record,
            },
            path,
        )

    fixed_z = torch.randn(
        config.sample_count,
        model_cfg.generator.latent_dim,
        generator=torch.Generator().manual_seed(config.seed + 1),
    ).to(dev)
    r_sweep = torch.linspace(-1, 1, config.sweep_points)
    faces_t = torch.from_numpy(dataset.faces).to(dev)

    @torch.no_grad()
    def evaluate(render: bool) -> dict[str, float]:
        """Held-out rank accuracy of D and the r sweep of G_ema (main process only)."""
        out: dict[str, float] = {}
        hi, hj, hl = data.holdout_pairs
        if num_attr and len(hi):
            scores = []
            for a in range(0, len(hi), 256):
                idx = torch.cat((hi[a : a + 256], hj[a : a + 256]))
                scores.append(D(*norm.normalize(data.raw(idx))).rank.chunk(2))
            si = torch.cat([s[0] for s in scores])
            sj = torch.cat([s[1] for s in scores])
            acc = ranking_accuracy(si, sj, hl.to(dev))
            for name, value in zip(attributes, acc.tolist(), strict=True):
                out[f"eval/holdout_rank_acc/{name}"] = value
        z = fixed_z.repeat_interleave(config.sweep_points, 0)  # (Z*S, latent)
        r = torch.zeros(len(z), num_attr, device=dev)
        if num_attr:
            r[:, 0] = r_sweep.to(dev).repeat(config.sample_count)
        meshes = generated_meshes(G_ema(z, r), norm, data.lift).reshape(
            config.sample_count, config.sweep_points, -1, 3
        )  # fmt: skip  (Z, S, V, 3)
        if num_attr:
            out.update(sweep_metrics(meshes, faces_t, dataset.structure.kind == "sphere"))
        if render:
            try:
                render_sweep(
                    meshes,
                    dataset.faces,
                    r_sweep if num_attr else torch.zeros(config.sweep_points),
                    _samples_dir(run_dir) / f"step-{step:07d}.png",
                    attributes[0] if num_attr else "r",
                )
            except Exception as exc:  # a render failure must not kill a long run
                out["render_error"] = str(exc)
        return out

    # -- 4. GAN phase -------------------------------------------------------------------------
    phases = {"GAN": total, "encoder": config.encoder_steps}
    log = RunLog(run_dir, phases, {"GAN": step, "encoder": encoder_step}, proc.main, progress)
    log.begin("GAN")
    tick, tick_step = time.perf_counter(), step
    metrics: dict[str, float] = {}
    critic_logs: dict[str, torch.Tensor] = {}
    coef_logs: dict[str, torch.Tensor] = {}
    while step < total:
        epoch = step // steps_per_epoch
        G.set_epoch(epoch)
        G_ema.set_epoch(epoch)
        use_chart_critic = step % config.chart_critic_every == 0
        if use_chart_critic:
            for _ in range(config.n_critic):
                critic_logs = chart_critic_step(ctx, G, D, opt_d)
        if Dc is not None:
            for _ in range(config.coefficient_critic_steps):
                coef_logs = coefficient_critic_step(ctx, G, Dc, opt_c)
        gen_logs = generator_step(ctx, G, D, Dc, opt_g, use_chart_critic, rank_ramp(config, step))
        update_ema(G_ema, G, min(config.ema_decay, (1 + step) / (10 + step)))
        step += 1

        # Reporting (main process), checkpoints (all processes gather RNG states).
        if step % config.log_every == 0 or step == total:
            now = time.perf_counter()
            metrics = step_metrics(critic_logs, coef_logs, gen_logs)
            metrics.update(epoch=epoch, steps_per_s=(step - tick_step) / max(now - tick, 1e-9))
            tick, tick_step = now, step
            if proc.main and (step % config.eval_every == 0 or step == total):
                every = config.sample_every
                metrics.update(evaluate(render=every > 0 and (step % every == 0 or step == total)))
            log.record(step, metrics)
        log.advance(
            {k.split("/")[-1]: v for k, v in metrics.items() if k.startswith(("loss/c", "acc/"))}
        )
        if step % config.checkpoint_every == 0 and step < total:
            checkpoint()
        if config.snapshot_every and step % config.snapshot_every == 0:
            checkpoint(run_dir / f"checkpoint-step-{step:07d}.pt")
    if world > 1:  # replicas must agree; a non-zero spread means the gradient sync broke
        spread = {f"ddp/replica_spread/{name}": distributed.replica_spread(net, proc)
                  for name, net in (("generator", G), ("critic", D))}  # fmt: skip
        log.record(step, spread)
    if config.recentre and offset is None:  # every process: E trains on the re-centred G
        with torch.no_grad():
            real_c = basis.coefficients(data.verts[data.train_meshes]).to(dev)
        offset, offset_record = fit_offset(G_ema, real_c, num_attr, seed=config.seed)
        G_ema.coefficient_offset.copy_(offset)
        log.record(step, {"recentre/mean_vertex_shift_mm": offset_record["mean_vertex_shift_mm"]})
    if config.calibrate and num_attr and calibration is None and proc.main:
        t0 = time.perf_counter()
        calibration, calibration_record, scorer = fit_slider(
            config, dataset, attributes, model_cfg.generator.latent_dim,
            lambda z, r: generated_meshes(G_ema(z, r), norm, data.lift),
            lambda z, r: D(*critic_inputs(G_ema(z, r))).rank,
            lambda: real_rank_scores(D, data, norm), dev,
        )  # fmt: skip
        values = {"calibration/seconds": time.perf_counter() - t0}
        for q, a in enumerate(attributes):
            values[f"calibration/low/{a}"] = float(calibration.low[q])
            values[f"calibration/high/{a}"] = float(calibration.high[q])
        log.record(step, values)
    checkpoint()

    # -- 5. encoder phase ---------------------------------------------------------------------
    log.begin("encoder")
    values = {}
    while encoder_step < config.encoder_steps:
        enc_logs = encoder_step_(ctx, G_ema, E, opt_e, gen_enc)
        encoder_step += 1
        if encoder_step % config.log_every == 0 or encoder_step == config.encoder_steps:
            values = {f"encoder/{k}": v.item() for k, v in enc_logs.items()}
            log.record(step + encoder_step, values)
        log.advance({k.split("/")[-1]: v for k, v in values.items()})
        if encoder_step % config.checkpoint_every == 0 or encoder_step == config.encoder_steps:
            checkpoint()
    log.close()
    if proc.main:
        print(f"wrote {ckpt_path}: {log.summary()}")
    distributed.barrier(proc)
    distributed.teardown(proc)
    return ckpt_path


def step_metrics(
    critic: dict[str, torch.Tensor], coefficient: dict[str, torch.Tensor], gen: dict
) -> dict[str, float]:
    """The log record of the last chart-critic, coefficient-critic and generator steps."""
    out = {f"loss/{k}": v.item() for k, v in (*critic.items(), *coefficient.items(),
           *gen.items()) if v.dim() == 0}  # fmt: skip
    if "rank_i" in critic:
        out["acc/rank_real"] = ranking_accuracy(
            critic["rank_i"], critic["rank_j"], critic["labels"]
        )[0].item()
    if "g_rank_1" in gen:
        labels = (gen["g_r_1"] > gen["g_r_2"]).long()
        out["acc/rank_fake"] = ranking_accuracy(gen["g_rank_1"], gen["g_rank_2"], labels)[0].item()
    return out


def _samples_dir(run_dir: Path) -> Path:
    path = run_dir / "samples"
    path.mkdir(exist_ok=True)
    return path
