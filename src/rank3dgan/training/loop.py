"""The Rank3DGAN training loop (paper §3; docs/training.md). :func:`train` reads top to bottom:

1. resolve the config against the dataset; write ``RUN/config.json`` first;
2. charts from the dataset's vertices through W on the device; fit the normalisation;
3. build G, D, E (and the coefficient critic D_c when it is on), the EMA of G and the
   optimizers; restore everything on ``--resume`` (steps 1 to 3: :mod:`rank3dgan.training.run`);
4. GAN phase (:func:`gan_phase`), per step: every ``chart_critic_every`` steps n_critic
   chart-critic steps L_D = mean D(G(z, r)) - mean D(x) + lambda GP + L_rank(real pairs, fresh
   every batch); ``coefficient_critic_steps`` steps of D_c on the basis coefficients; then one
   generator step L_G = -mean D(G(z, r)) + nu L_rank(G pairs, 1[r1 > r2]) (+ D_c's terms and
   the least-change penalty); then the re-centring (:func:`recentre`) and the slider
   calibration (:func:`calibrate`) of G_ema;
5. encoder phase (:func:`encoder_phase`): ||G(E(x)) - x||^2 on real charts
   (+ ||E(G(z, r)) - (z, r)||^2), G frozen;
6. logs, evaluations (:func:`evaluate_run`), sample renders and atomic checkpoints
   (:func:`save_run`) along the way and at the end.

The arithmetic of each step is in :mod:`rank3dgan.training.steps`; resuming (RNG states, the
fields a resumed run may change) in :mod:`rank3dgan.training.resume`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import torch

from rank3dgan.models.losses import ranking_accuracy
from rank3dgan.trained.checkpoint import save_checkpoint
from rank3dgan.trained.config import TrainConfig, TrainingError
from rank3dgan.training import distributed
from rank3dgan.training.monitor import RunLog, render_sweep, sweep_metrics
from rank3dgan.training.recentre import fit_offset
from rank3dgan.training.resume import get_rng
from rank3dgan.training.run import Run, build_run, open_run, resolve
from rank3dgan.training.slider import fit_slider
from rank3dgan.training.steps import (
    chart_critic_step,
    coefficient_critic_step,
    generator_meshes,
    generator_step,
    update_ema,
)
from rank3dgan.training.steps import encoder_step as encoder_step_

__all__ = ["resolve", "train"]

EMA_DECAY = 0.999
"""Decay of the moving average of G's weights that samples and the output use (warmed up
over the first steps as ``(1 + step) / (10 + step)``)."""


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
    state = open_run(run_dir, config, resolved, proc, resume)

    # -- 2, 3. data, models, optimizers, RNG --------------------------------------------------
    run = build_run(config, resolved, dataset, proc, run_dir, state)

    # -- 4. GAN phase, then the re-centring and the slider of G_ema ---------------------------
    phases = {"GAN": run.total_steps, "encoder": config.encoder_steps}
    counts = {"GAN": run.step, "encoder": run.encoder_step}
    log = RunLog(run_dir, phases, counts, proc.main, progress)
    gan_phase(run, log)
    if proc.world_size > 1:  # replicas must agree; a non-zero spread means the gradient sync broke
        nets = {"generator": run.generator, "critic": run.critic}
        spread = {
            f"ddp/replica_spread/{k}": distributed.replica_spread(v, proc) for k, v in nets.items()
        }
        log.record(run.step, spread)
    if config.recentre and run.offset is None:  # every process: E trains on the re-centred G
        recentre(run, log)
    if config.calibrate and run.num_attributes and run.calibration is None and proc.main:
        calibrate(run, log)
    save_run(run)

    # -- 5. encoder phase ---------------------------------------------------------------------
    encoder_phase(run, log)
    log.close()
    if proc.main:
        print(f"wrote {run.checkpoint_path}: {log.summary()}")
    distributed.barrier(proc)
    distributed.teardown(proc)
    return run.checkpoint_path


def gan_phase(run: Run, log: RunLog) -> None:
    """GAN steps from ``run.step`` to the total: the critics, then G and its EMA; logs,
    evaluations and checkpoints along the way."""
    config, ctx, total = run.config, run.ctx, run.total_steps
    G, G_ema, D, Dc = run.generator, run.generator_ema, run.critic, run.coefficient_critic
    log.begin("GAN")
    tick, tick_step = time.perf_counter(), run.step
    metrics: dict[str, float] = {}
    critic_logs: dict[str, torch.Tensor] = {}
    coef_logs: dict[str, torch.Tensor] = {}
    while run.step < total:
        step = run.step
        epoch = step // run.steps_per_epoch
        G.set_epoch(epoch)
        G_ema.set_epoch(epoch)
        use_chart_critic = step % config.chart_critic_every == 0
        if use_chart_critic:
            for _ in range(config.n_critic):
                critic_logs = chart_critic_step(ctx, G, D, run.optim_critic)
        if Dc is not None:
            for _ in range(config.coefficient_critic_steps):
                coef_logs = coefficient_critic_step(ctx, G, Dc, run.optim_coefficient_critic)
        gen_logs = generator_step(ctx, G, D, Dc, run.optim_generator, use_chart_critic)
        update_ema(G_ema, G, min(EMA_DECAY, (1 + step) / (10 + step)))
        run.step = step = step + 1

        # Reporting (main process), checkpoints (all processes gather RNG states).
        if step % config.log_every == 0 or step == total:
            now = time.perf_counter()
            metrics = step_metrics(critic_logs, coef_logs, gen_logs)
            metrics.update(epoch=epoch, steps_per_s=(step - tick_step) / max(now - tick, 1e-9))
            tick, tick_step = now, step
            if run.proc.main and (step % config.eval_every == 0 or step == total):
                every = config.sample_every
                render = every > 0 and (step % every == 0 or step == total)
                metrics.update(evaluate_run(run, render))
            log.record(step, metrics)
        log.advance(
            {k.split("/")[-1]: v for k, v in metrics.items() if k.startswith(("loss/c", "acc/"))}
        )
        if step % config.checkpoint_every == 0 and step < total:
            save_run(run)
        if config.snapshot_every and step % config.snapshot_every == 0:
            save_run(run, run.run_dir / f"checkpoint-step-{step:07d}.pt")


def recentre(run: Run, log: RunLog) -> None:
    """Fit G_ema's mean offset of the basis coefficients to the real meshes'
    (:mod:`rank3dgan.training.recentre`), so E trains on the re-centred G."""
    data = run.data
    with torch.no_grad():
        real_c = run.basis.coefficients(data.verts[data.train_meshes]).to(run.device)
    run.offset, run.offset_record = fit_offset(
        run.generator_ema, real_c, run.num_attributes, seed=run.config.seed
    )
    run.generator_ema.coefficient_offset.copy_(run.offset)
    shift = run.offset_record["mean_vertex_shift_mm"]
    log.record(run.step, {"recentre/mean_vertex_shift_mm": shift})


def calibrate(run: Run, log: RunLog) -> None:
    """Fit the slider calibration and the attribute scorer of G_ema (main process)."""
    G_ema, norm, data = run.generator_ema, run.ctx.norm, run.data
    t0 = time.perf_counter()
    run.calibration, run.calibration_record, run.scorer = fit_slider(
        run.config, run.dataset, run.attributes, run.latent_dim,
        lambda z, r: generator_meshes(G_ema, z, r, norm, data.lift), run.device,
    )  # fmt: skip
    values = {"calibration/seconds": time.perf_counter() - t0}
    for q, a in enumerate(run.attributes):
        values[f"calibration/low/{a}"] = float(run.calibration.low[q])
        values[f"calibration/high/{a}"] = float(run.calibration.high[q])
    log.record(run.step, values)


def encoder_phase(run: Run, log: RunLog) -> None:
    """Encoder steps from ``run.encoder_step`` to ``encoder_steps`` on the frozen G_ema."""
    config = run.config
    log.begin("encoder")
    values: dict[str, float] = {}
    while run.encoder_step < config.encoder_steps:
        enc_logs = encoder_step_(
            run.ctx, run.generator_ema, run.encoder, run.optim_encoder, run.gen_enc
        )
        run.encoder_step += 1
        done = run.encoder_step == config.encoder_steps
        if run.encoder_step % config.log_every == 0 or done:
            values = {f"encoder/{k}": v.item() for k, v in enc_logs.items()}
            log.record(run.step + run.encoder_step, values)
        log.advance({k.split("/")[-1]: v for k, v in values.items()})
        if run.encoder_step % config.checkpoint_every == 0 or done:
            save_run(run)


def save_run(run: Run, path: Path | None = None) -> None:
    """Write the run's checkpoint atomically (default ``RUN/checkpoint-last.pt``).

    Every process calls it: the RNG states of all of them are gathered; the main one writes.
    """
    proc = run.proc
    rngs = distributed.gather_objects(get_rng(run.gen, run.gen_enc, run.device), proc)
    if not proc.main:
        return
    resolved, dataset = run.resolved, run.dataset
    Dc, opt_c = run.coefficient_critic, run.optim_coefficient_critic
    save_checkpoint(
        {
            "resolved": resolved,
            "config": resolved["config"],
            "model_config": resolved["model_config"],
            "step": run.step,
            "epoch": run.step // run.steps_per_epoch,
            "encoder_step": run.encoder_step,
            "generator": run.generator.state_dict(),
            "generator_ema": run.generator_ema.state_dict(),
            "critic": run.critic.state_dict(),
            "encoder": run.encoder.state_dict(),
            "optim_generator": run.optim_generator.state_dict(),
            "optim_critic": run.optim_critic.state_dict(),
            "optim_encoder": run.optim_encoder.state_dict(),
            "coefficient_critic": Dc.state_dict() if Dc is not None else None,
            "optim_coefficient_critic": opt_c.state_dict() if opt_c is not None else None,
            "rng": rngs,
            "structure": dataset.structure.to_json(),
            "template_verts": torch.from_numpy(dataset.template_verts.copy()),
            "faces": torch.from_numpy(dataset.faces.copy()),
            "chart_size": resolved["chart_size"],
            "attribute_names": list(run.attributes),
            "normalizer": run.normalizer.state(),
            "basis": run.basis.state() if run.basis is not None else None,
            "calibration": run.calibration.state() if run.calibration is not None else None,
            "calibration_record": run.calibration_record,
            "scorer": run.scorer.state() if run.scorer is not None else None,
            "coefficient_offset": run.offset.cpu() if run.offset is not None else None,
            "coefficient_offset_record": run.offset_record,
        },
        path or run.checkpoint_path,
    )


@torch.no_grad()
def evaluate_run(run: Run, render: bool) -> dict[str, float]:
    """Held-out rank accuracy of D and the r sweep of G_ema (main process only)."""
    config, data, norm, dev = run.config, run.data, run.ctx.norm, run.device
    num_attr, attributes, dataset = run.num_attributes, run.attributes, run.dataset
    out: dict[str, float] = {}
    hi, hj, hl = data.holdout_pairs
    if num_attr and len(hi):
        scores = []
        for a in range(0, len(hi), 256):
            idx = torch.cat((hi[a : a + 256], hj[a : a + 256]))
            scores.append(run.critic(norm.normalize(data.raw(idx))).rank.chunk(2))
        si = torch.cat([s[0] for s in scores])
        sj = torch.cat([s[1] for s in scores])
        acc = ranking_accuracy(si, sj, hl.to(dev))
        for name, value in zip(attributes, acc.tolist(), strict=True):
            out[f"eval/holdout_rank_acc/{name}"] = value
    r_sweep = torch.linspace(-1, 1, config.sweep_points)
    z = run.fixed_z.repeat_interleave(config.sweep_points, 0)  # (Z*S, latent)
    r = torch.zeros(len(z), num_attr, device=dev)
    if num_attr:
        r[:, 0] = r_sweep.to(dev).repeat(config.sample_count)
    meshes = generator_meshes(run.generator_ema, z, r, norm, data.lift).reshape(
        config.sample_count, config.sweep_points, -1, 3
    )  # fmt: skip  (Z, S, V, 3)
    if num_attr:
        faces = torch.from_numpy(dataset.faces).to(dev)
        out.update(sweep_metrics(meshes, faces, dataset.structure.kind == "sphere"))
    if render:
        try:
            render_sweep(
                meshes,
                dataset.faces,
                r_sweep if num_attr else torch.zeros(config.sweep_points),
                _samples_dir(run.run_dir) / f"step-{run.step:07d}.png",
                attributes[0] if num_attr else "r",
            )
        except Exception as exc:  # a render failure must not kill a long run
            out["render_error"] = str(exc)
    return out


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
