"""``rank3dgan evaluate``: every metric of docs/evaluation.md on one checkpoint and its dataset.

    report = evaluate("RUN/checkpoint-last.pt", "data/lite", fcn="fcn.pt", out_dir="RUN/eval")

Sets: generated meshes G(z, r) with z ~ N(0, I), r ~ U(-1, 1)^A; the dataset's held-out
meshes (the reference of every distribution metric); a capped subset of its training meshes
(nearest-real distances, the ridge estimator's fit, the spread of each measure).

This module makes the sets and composes the sections: mean-FID / KID (:mod:`.fid_section`),
ranking (:mod:`.ranking_section`), estimators and slider control (:mod:`.control_section`),
editing and transfer (:mod:`.editing_section`),
distribution metrics, the encoder round trip, and the rows against the targets of docs/targets.md
(:mod:`.targets`). "Pipeline" is defined in :mod:`.mesh_sets`.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.config import EvalConfig
from rank3dgan.evaluation.control_section import RELATED as RELATED
from rank3dgan.evaluation.control_section import (
    References,
    control_report,
    estimator_report,
    known_attributes,
)
from rank3dgan.evaluation.distribution import mesh_distances, mmd_cov, nearest_real, one_nna
from rank3dgan.evaluation.editing_section import editing_report
from rank3dgan.evaluation.estimators import RidgeEstimator
from rank3dgan.evaluation.fcn import ChartFeatureNet
from rank3dgan.evaluation.fid_section import fid_report, resolve_fcn
from rank3dgan.evaluation.mesh_sets import check_match, generate, pipeline, real_charts, up_axis
from rank3dgan.evaluation.ranking_section import ranking_report
from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.evaluation.report import strip_private
from rank3dgan.evaluation.targets import TARGETS as TARGETS
from rank3dgan.evaluation.targets import secondary_rows, target_rows
from rank3dgan.trained.checkpoint import CheckpointFile

MM = 1000.0


def evaluate(
    checkpoint: Any,
    data_dir: str | os.PathLike,
    fcn: str | os.PathLike | ChartFeatureNet | None = None,
    out_dir: str | os.PathLike | None = None,
    n_samples: int | None = None,
    device: str | torch.device = "cpu",
    config: EvalConfig = EvalConfig(),  # noqa: B008 (frozen, so one shared default is safe)
    calibrated: bool = True,
) -> dict[str, Any]:
    """Evaluate a trained model on a dataset.

    Args:
        checkpoint: a checkpoint path or a loaded ``TrainedModel``.
        data_dir: the dataset directory it was trained on (same template).
        fcn: chart FCN checkpoint (``rank3dgan train-fcn``) or a loaded one; None trains a
            quick one now (``config.fcn_steps``) and says so in ``fcn.source``.
        out_dir: also write ``results.json``, ``report.md`` and plots there.
        n_samples: generated meshes (overrides ``config.n_samples``).
        device: where the networks run.
        config: sizes and seeds.
        calibrated: apply the checkpoint's slider calibration (when it has one and its
            config enables it); False sweeps G's own r from -1 to 1.

    Returns:
        One JSON-able dict: mean_fid, kid, ranking_accuracy, control, mmd_mm, cov, one_nna,
        reconstruction_mm, nearest_real, estimator, fcn, targets, seconds.

    Raises:
        EvaluationError: a dataset that does not match the checkpoint, no held-out meshes, or
            a bad FCN.
    """
    from rank3dgan.data import load_dataset

    start = time.perf_counter()
    timings: dict[str, float] = {}
    cfg = config if n_samples is None else EvalConfig(**{**asdict(config), "n_samples": n_samples})
    if cfg.n_samples < 2:
        raise EvaluationError(f"n_samples must be >= 2, got {cfg.n_samples}")
    model = _load(checkpoint, device, calibrated)
    ds = load_dataset(data_dir)
    check_match(model, ds)
    rng = np.random.default_rng(cfg.seed)
    sets = real_sets(model, ds, cfg, rng)
    timings["real_pipeline"] = time.perf_counter() - start

    # -- generated set --------------------------------------------------------------------
    t = time.perf_counter()
    gen_charts, gen_verts = generated_set(model, cfg)
    timings["generate"] = time.perf_counter() - t
    report = _header(checkpoint, model, ds, cfg, sets)

    # -- mean-FID / KID on FCN features ---------------------------------------------------
    t = time.perf_counter()
    net, fcn_info = resolve_fcn(fcn, data_dir, ds, cfg, device)
    report.update(fid_report(net, real_charts(model, sets.real_holdout), gen_charts, cfg, rng))
    report["fcn"] = fcn_info
    timings["fid"] = time.perf_counter() - t

    # -- ranking accuracy -------------------------------------------------------------------
    t = time.perf_counter()
    report["ranking_accuracy"] = ranking_report(model, ds, cfg)
    timings["ranking"] = time.perf_counter() - t

    # -- estimators and attribute control -------------------------------------------------
    t = time.perf_counter()
    near_pipe = nearest_real(mesh_distances(sets.pipe_holdout, sets.real_train))
    near_raw = nearest_real(mesh_distances(sets.real_holdout, sets.real_train))
    near_ref = near_raw if sets.exact else near_pipe
    report.update(control_section(model, ds, cfg, sets, near_ref["mean_mm"]))
    timings["control"] = time.perf_counter() - t

    # -- distribution metrics ------------------------------------------------------------
    t = time.perf_counter()
    report.update(distribution_section(gen_verts, sets.real_holdout, rng))
    near_gen = nearest_real(mesh_distances(gen_verts, sets.real_train))
    report["nearest_real"] = nearest_report(near_gen, near_pipe, near_raw, sets.exact)
    timings["distribution"] = time.perf_counter() - t

    # -- encoder round trip ---------------------------------------------------------------
    t = time.perf_counter()
    report.update(reconstruction_section(model, sets, cfg.batch))
    timings["reconstruction"] = time.perf_counter() - t

    t = time.perf_counter()
    if cfg.editing_meshes > 0 and model.attribute_names:
        report["editing"] = editing_report(model, ds, cfg.editing_meshes, cfg.editing_pairs,
                                           cfg.editing_edits, cfg.seed)  # fmt: skip
    timings["editing"] = time.perf_counter() - t

    report["targets"] = target_rows(report, ds.structure.kind == "sphere")
    report["secondary"] = secondary_rows(report)
    timings["total"] = time.perf_counter() - start
    report["seconds"] = timings
    if out_dir is not None:
        from rank3dgan.evaluation.report import write_report  # imports matplotlib lazily

        extras = {"near_gen": near_gen["values"], "near_pipe": near_ref["values"]}
        report["report"] = str(write_report(report, out_dir, model, ds, cfg, extras))
    return strip_private(report)


@dataclass(frozen=True)
class RealSets:
    """The real meshes the sections compare generated ones with."""

    holdout: np.ndarray
    """(H,) indices of the dataset's held-out meshes (the distribution metrics' reference)."""
    train: np.ndarray
    """(T,) indices of training meshes, at most ``max_train_reference`` of them."""
    real_holdout: np.ndarray
    """(H, V, 3) their vertices, metres."""
    real_train: np.ndarray
    """(T, V, 3)."""
    pipe_holdout: np.ndarray
    """(H, V, 3) the held-out meshes through the chart -> mesh pipeline."""
    pipe_train: np.ndarray
    """(T, V, 3)."""
    exact: bool
    """G makes vertices (basis output), so generated meshes compare with the raw meshes;
    otherwise with meshes that went through the same lift (:mod:`.mesh_sets`)."""

    @property
    def ref_holdout(self) -> np.ndarray:
        return self.real_holdout if self.exact else self.pipe_holdout

    @property
    def ref_train(self) -> np.ndarray:
        return self.real_train if self.exact else self.pipe_train


def real_sets(model: Any, ds: Any, cfg: EvalConfig, rng: np.random.Generator) -> RealSets:
    """The held-out meshes and a capped subset of the training meshes, raw and through the
    pipeline (``rng`` draws the subset).

    Raises:
        EvaluationError: fewer than 4 held-out meshes.
    """
    holdout = np.flatnonzero(ds.mesh_split == 1)
    train = np.flatnonzero(ds.mesh_split == 0)
    if len(holdout) < 4:
        raise EvaluationError(
            f"{ds.path}: {len(holdout)} held-out meshes; prepare it with --holdout > 0"
        )
    if len(train) > cfg.max_train_reference:
        train = np.sort(rng.choice(train, cfg.max_train_reference, replace=False))
    real_holdout = np.asarray(ds.verts[holdout], np.float32)  # (H, V, 3)
    real_train = np.asarray(ds.verts[train], np.float32)  # (T, V, 3)
    exact = getattr(model.generator, "config", None) is not None and (
        getattr(model.generator.config, "output", "charts") == "basis"
    )
    return RealSets(
        holdout, train, real_holdout, real_train,
        pipeline(model, real_holdout, cfg.batch), pipeline(model, real_train, cfg.batch), exact,
    )  # fmt: skip


def generated_set(model: Any, cfg: EvalConfig) -> tuple[Any, np.ndarray]:
    """``n_samples`` meshes G(z, r), z ~ N(0, I) and r ~ U(-1, 1)^A drawn from ``cfg.seed``.

    Returns:
        Their charts and vertices (N, V, 3), as :func:`.mesh_sets.generate` gives them.
    """
    z = model.sample_latents(cfg.n_samples, seed=cfg.seed)
    g = torch.Generator().manual_seed(cfg.seed)
    r = (torch.rand(cfg.n_samples, model.num_attributes, generator=g) * 2 - 1).to(model.device)
    return generate(model, z, r, cfg.batch)


def nearest_report(near_gen: dict, near_pipe: dict, near_raw: dict, exact: bool) -> dict:
    """``nearest_real``: how far generated meshes lie from their nearest training mesh, over
    how far held-out meshes (raw when G makes vertices, else through the pipeline) lie."""
    near_ref = near_raw if exact else near_pipe
    return {
        "generated_mm": near_gen["mean_mm"],
        "holdout_pipeline_mm": near_pipe["mean_mm"],
        "holdout_raw_mm": near_raw["mean_mm"],
        "reference": "raw held-out meshes (G makes vertices)"
        if exact
        else ("held-out meshes through the same chart -> mesh pipeline"),
        "ratio": near_gen["mean_mm"] / max(near_ref["mean_mm"], 1e-12),
        "generated_median_mm": near_gen["median_mm"],
        "holdout_pipeline_median_mm": near_pipe["median_mm"],
    }


def _load(checkpoint: Any, device: str | torch.device, calibrated: bool) -> Any:
    """The ``TrainedModel`` of a checkpoint path or ``CheckpointFile`` (a model as it is)."""
    from rank3dgan.trained import load_checkpoint

    if isinstance(checkpoint, (str, os.PathLike, CheckpointFile)):
        return load_checkpoint(checkpoint, device, calibrated=calibrated)
    return checkpoint


def _header(checkpoint: Any, model: Any, ds: Any, cfg: EvalConfig, sets: RealSets) -> dict:
    """The report's first fields: what was evaluated, on what, with how many meshes."""
    if isinstance(checkpoint, CheckpointFile):
        name = str(checkpoint.path)
    else:
        name = str(checkpoint) if isinstance(checkpoint, (str, os.PathLike)) else None
    calibration = model.calibration
    return {
        "checkpoint": name,
        "data": str(ds.path),
        "step": int(model.step),
        "attributes": list(model.attribute_names),
        "counts": {
            "generated": cfg.n_samples,
            "holdout": len(sets.holdout),
            "train_reference": len(sets.train),
        },
        "config": asdict(cfg),
        "calibration": None
        if calibration is None
        else {
            "low": calibration.low.tolist(),
            "high": calibration.high.tolist(),
            "note": "user r in [-1, 1] maps linearly onto G's r in [low, high]",
        },
    }


def control_section(
    model: Any, ds: Any, cfg: EvalConfig, sets: RealSets, holdout_nearest_mm: float
) -> dict[str, Any]:
    """``estimator``, ``geometric_real`` and ``control``: the ridge estimator of the known
    attributes, the real measures' spread and each slider's effect and leakage
    (:mod:`.control_section`)."""
    names, targets_train, targets_holdout = known_attributes(ds, sets.train, sets.holdout)
    ridge = RidgeEstimator.fit(sets.ref_train, targets_train, names) if names else None
    refs = References(
        ds, sets.real_train, ds.structure.kind == "sphere", up_axis(ds), holdout_nearest_mm,
        ridge, targets_train,
    )  # fmt: skip
    return {
        "estimator": estimator_report(ridge, sets.ref_holdout, targets_holdout, names),
        "geometric_real": {
            k: {"mean": float(v.mean()), "sd": float(v.std()), "p2": float(np.percentile(v, 2)),
                "p98": float(np.percentile(v, 98))}
            for k, v in refs.train_measures.items()
        },
        "control": control_report(model, ds, cfg, ridge, names, refs, holdout_nearest_mm),
    }  # fmt: skip


def distribution_section(
    gen_verts: np.ndarray, real_holdout: np.ndarray, rng: np.random.Generator
) -> dict[str, Any]:
    """MMD, COV and 1-NNA of as many generated meshes (M, V, 3) as held-out ones, the held-out
    ones in an order ``rng`` draws."""
    m = min(len(gen_verts), len(real_holdout))
    gen_m = gen_verts[:m]
    ref_m = real_holdout[rng.permutation(len(real_holdout))[:m]]
    d_gr = mesh_distances(gen_m, ref_m)
    out = dict(mmd_cov(d_gr))
    out.update(one_nna(mesh_distances(gen_m, gen_m), d_gr, mesh_distances(ref_m, ref_m)))
    out["distribution_meshes"] = m
    return out


def reconstruction_section(model: Any, sets: RealSets, batch: int) -> dict[str, float]:
    """Mean per-vertex error (mm) of G(E(x)) on the held-out meshes, with and without E's
    refinement steps, and of the chart pipeline alone."""
    real = sets.real_holdout
    recon = np.concatenate([
        model.reconstruct(torch.from_numpy(real[s : s + batch])).cpu().numpy()
        for s in range(0, len(real), batch)
    ])  # fmt: skip
    enc_only = np.concatenate([
        model.meshes(*model.encode(
            torch.from_numpy(real[s : s + batch]), refine_steps=0)).cpu().numpy()
        for s in range(0, len(real), batch)
    ])  # fmt: skip
    return {
        "reconstruction_mm": float(np.linalg.norm(recon - real, axis=-1).mean() * MM),
        "reconstruction_encoder_only_mm": float(
            np.linalg.norm(enc_only - real, axis=-1).mean() * MM
        ),
        "pipeline_roundtrip_mm": float(
            np.linalg.norm(sets.pipe_holdout - real, axis=-1).mean() * MM
        ),
    }


# Names this module held before its sections moved out, kept for code that imports
# them from here: tests use _check_match, benchmarks/fid_curve.py _generate and _real_charts.
# EvalConfig, TARGETS and RELATED are imported above under their own names for the same reason.
_References, _known_attributes, _estimator_report, _control = (
    References, known_attributes, estimator_report, control_report
)  # fmt: skip
_check_match, _real_charts, _pipeline, _generate, _up_axis = (
    check_match, real_charts, pipeline, generate, up_axis
)  # fmt: skip
_fcn, _ranking, _targets, _secondary = resolve_fcn, ranking_report, target_rows, secondary_rows
