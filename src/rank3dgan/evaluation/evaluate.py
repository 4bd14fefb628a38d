"""``rank3dgan evaluate``: every metric of DESIGN.md §6 on one checkpoint and its dataset.

    report = evaluate("RUN/checkpoint-last.pt", "data/lite", fcn="fcn.pt", out_dir="RUN/eval")

Sets: generated meshes G(z, r) with z ~ N(0, I), r ~ U(-1, 1)^A; the dataset's held-out
meshes (the reference of every distribution metric); a capped subset of its training meshes
(nearest-real distances, the ridge estimator's fit, the spread of each measure).

"Pipeline" below means what a generated mesh goes through after G: real charts W @ verts are
normalised, denormalised and lifted by the cone-smoothed L, so real and generated meshes are
measured after the same smoothing (DESIGN.md §6 caution).
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.control import (
    data_spread,
    dynamic_range,
    leakage,
    monotonic_rate,
    sweep_spearman,
)
from rank3dgan.evaluation.distribution import mesh_distances, mmd_cov, nearest_real, one_nna
from rank3dgan.evaluation.estimators import GEOMETRIC_PROXY, RidgeEstimator, geometric_measures
from rank3dgan.evaluation.fcn import ChartFeatureNet, load_fcn, train_fcn
from rank3dgan.evaluation.frechet import kid, mean_fid
from rank3dgan.evaluation.ranking import ranking_accuracy
from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.evaluation.report import strip_private

MM = 1000.0
TARGETS = {  # DESIGN.md §7
    "ranking_accuracy": 0.97,
    "control_rho_cpu": 0.9,
    "control_rho_paper": 0.95,
    "leakage": 0.3,
    "dynamic_range": 0.5,
    "nearest_real_ratio": 1.5,
}


@dataclass(frozen=True)
class EvalConfig:
    """Sizes and seeds of one evaluation."""

    n_samples: int = 256
    """Generated meshes for mean-FID, KID and the distribution metrics."""
    sweep_latents: int = 16
    """M, latents z per attribute sweep."""
    sweep_steps: int = 9
    """K, values of r from -1 to 1 per sweep."""
    kid_subsets: int = 100
    """Random subsets for KID and its standard error."""
    kid_subset_size: int = 1000
    """Largest KID subset."""
    gap_bins: int = 4
    """Equal-count bins of the attribute gap for the ranking accuracy."""
    max_train_reference: int = 2000
    """Training meshes (at most) for nearest-real distances, the ridge fit and data spreads."""
    fcn_steps: int = 400
    """Steps of the quick FCN trained when none is given."""
    batch: int = 64
    """Meshes per forward pass."""
    seed: int = 0
    """Seeds z, r and every subset draw."""


def evaluate(
    checkpoint: Any,
    data_dir: str | os.PathLike,
    fcn: str | os.PathLike | ChartFeatureNet | None = None,
    out_dir: str | os.PathLike | None = None,
    n_samples: int | None = None,
    device: str | torch.device = "cpu",
    config: EvalConfig = EvalConfig(),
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

    Returns:
        One JSON-able dict: mean_fid, kid, ranking_accuracy, control, mmd_mm, cov, one_nna,
        reconstruction_mm, nearest_real, estimator, fcn, targets, seconds.

    Raises:
        EvaluationError: a dataset that does not match the checkpoint, no held-out meshes, or
            a bad FCN.
    """
    from rank3dgan.data import load_dataset
    from rank3dgan.training.checkpoint import load_checkpoint

    start = time.perf_counter()
    timings: dict[str, float] = {}
    cfg = config if n_samples is None else EvalConfig(**{**asdict(config), "n_samples": n_samples})
    if cfg.n_samples < 2:
        raise EvaluationError(f"n_samples must be >= 2, got {cfg.n_samples}")
    model = (
        load_checkpoint(checkpoint, device)
        if isinstance(checkpoint, (str, os.PathLike))
        else checkpoint
    )
    ds = load_dataset(data_dir)
    _check_match(model, ds)
    rng = np.random.default_rng(cfg.seed)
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
    pipe_holdout = _pipeline(model, real_holdout, cfg.batch)
    pipe_train = _pipeline(model, real_train, cfg.batch)
    timings["real_pipeline"] = time.perf_counter() - start

    # -- generated set --------------------------------------------------------------------
    t = time.perf_counter()
    z = model.sample_latents(cfg.n_samples, seed=cfg.seed)
    g = torch.Generator().manual_seed(cfg.seed)
    r = (torch.rand(cfg.n_samples, model.num_attributes, generator=g) * 2 - 1).to(model.device)
    gen_charts, gen_verts = _generate(model, z, r, cfg.batch)
    timings["generate"] = time.perf_counter() - t

    report: dict[str, Any] = {
        "checkpoint": str(checkpoint) if isinstance(checkpoint, (str, os.PathLike)) else None,
        "data": str(ds.path),
        "step": int(model.step),
        "attributes": list(model.attribute_names),
        "counts": {
            "generated": cfg.n_samples,
            "holdout": len(holdout),
            "train_reference": len(train),
        },
        "config": asdict(cfg),
    }

    # -- mean-FID / KID on FCN features ---------------------------------------------------
    t = time.perf_counter()
    net, fcn_info = _fcn(fcn, data_dir, ds, cfg, device)
    real_charts = _real_charts(model, real_holdout)
    f_real = net.features(real_charts).numpy()  # (H, K, D)
    f_gen = net.features(gen_charts).numpy()  # (G, K, D)
    half = len(f_real) // 2
    perm = rng.permutation(len(f_real))
    f_a, f_b = f_real[perm[:half]], f_real[perm[half : 2 * half]]
    kid_args = dict(num_subsets=cfg.kid_subsets, max_subset_size=cfg.kid_subset_size, seed=cfg.seed)
    fid_all = mean_fid(f_gen, f_real)
    report["mean_fid"] = fid_all["mean_fid"]
    report["mean_fid_per_chart"] = fid_all["per_chart"]
    report["mean_fid_matched"] = mean_fid(f_gen[: len(f_b)], f_a)["mean_fid"]
    report["mean_fid_real_floor"] = mean_fid(f_b, f_a)["mean_fid"]
    report["kid"] = kid(f_gen, f_real, **kid_args)
    report["kid_real_floor"] = kid(f_b, f_a, **kid_args)
    report["fid_note"] = (
        "mean_fid: all generated vs all held-out; mean_fid_matched: generated vs held-out half A "
        "with as many generated as half B; mean_fid_real_floor: half B vs half A (same sizes)"
    )
    report["fcn"] = fcn_info
    timings["fid"] = time.perf_counter() - t

    # -- ranking accuracy -------------------------------------------------------------------
    t = time.perf_counter()
    report["ranking_accuracy"] = _ranking(model, ds, cfg)
    timings["ranking"] = time.perf_counter() - t

    # -- estimators and attribute control -------------------------------------------------
    t = time.perf_counter()
    near_pipe = nearest_real(mesh_distances(pipe_holdout, real_train))
    names, targets_train, targets_holdout = _known_attributes(ds, train, holdout)
    closed = ds.structure.kind == "sphere"
    up_axis = _up_axis(ds)
    ridge = RidgeEstimator.fit(pipe_train, targets_train, names) if names else None
    report["estimator"] = _estimator_report(ridge, pipe_holdout, targets_holdout, names)
    geo_train = geometric_measures(pipe_train, ds.faces, closed, up_axis)
    report["geometric_real"] = {
        k: {"mean": float(v.mean()), "spread_p5_p95": data_spread(v)} for k, v in geo_train.items()
    }
    report["control"] = _control(
        model, ds, cfg, ridge, names, targets_train, geo_train, closed, up_axis, real_train
    )
    holdout_near = near_pipe["mean_mm"]
    for entry in (report["control"] or {}).values():
        if isinstance(entry, dict):
            # The ridge extrapolates off the data manifold (DESIGN.md §6): flag its numbers
            # when the sweep meshes are much further from real ones than held-out meshes are.
            ratio = entry["sweep_nearest_real_mm"] / max(float(holdout_near), 1e-12)
            entry["sweep_nearest_real_ratio"] = ratio
            entry["ridge_trusted"] = bool(ratio <= 2.0)
    timings["control"] = time.perf_counter() - t

    # -- distribution metrics ------------------------------------------------------------
    t = time.perf_counter()
    m = min(len(gen_verts), len(real_holdout))
    gen_m = gen_verts[:m]
    ref_m = real_holdout[rng.permutation(len(real_holdout))[:m]]
    d_gr = mesh_distances(gen_m, ref_m)
    report.update(mmd_cov(d_gr))
    report.update(one_nna(mesh_distances(gen_m, gen_m), d_gr, mesh_distances(ref_m, ref_m)))
    report["distribution_meshes"] = m
    near_gen = nearest_real(mesh_distances(gen_verts, real_train))
    near_raw = nearest_real(mesh_distances(real_holdout, real_train))
    report["nearest_real"] = {
        "generated_mm": near_gen["mean_mm"],
        "holdout_pipeline_mm": near_pipe["mean_mm"],
        "holdout_raw_mm": near_raw["mean_mm"],
        "ratio": near_gen["mean_mm"] / max(near_pipe["mean_mm"], 1e-12),
        "generated_median_mm": near_gen["median_mm"],
        "holdout_pipeline_median_mm": near_pipe["median_mm"],
    }
    timings["distribution"] = time.perf_counter() - t

    # -- encoder round trip ---------------------------------------------------------------
    t = time.perf_counter()
    recon = np.concatenate([
        model.reconstruct(torch.from_numpy(real_holdout[s : s + cfg.batch])).cpu().numpy()
        for s in range(0, len(real_holdout), cfg.batch)
    ])  # fmt: skip
    report["reconstruction_mm"] = float(np.linalg.norm(recon - real_holdout, axis=-1).mean() * MM)
    report["pipeline_roundtrip_mm"] = float(
        np.linalg.norm(pipe_holdout - real_holdout, axis=-1).mean() * MM
    )
    timings["reconstruction"] = time.perf_counter() - t

    report["targets"] = _targets(report)
    timings["total"] = time.perf_counter() - start
    report["seconds"] = timings
    if out_dir is not None:
        from rank3dgan.evaluation.report import write_report  # imports matplotlib lazily

        extras = {"near_gen": near_gen["values"], "near_pipe": near_pipe["values"]}
        report["report"] = str(write_report(report, out_dir, model, ds, cfg, extras))
    return strip_private(report)


# ----------------------------------------------------------------------------------------------
# Helpers


def _check_match(model: Any, ds: Any) -> None:
    tv = np.asarray(model.template_verts)
    if tv.shape != ds.template_verts.shape or not np.array_equal(model.faces, ds.faces):
        raise EvaluationError(
            f"{ds.path}: its template ({ds.template_verts.shape[0]} vertices) is not the "
            f"checkpoint's ({tv.shape[0]}); evaluate on the dataset the model was trained on"
        )
    if np.abs(tv - ds.template_verts).max() > 1e-4:
        raise EvaluationError(f"{ds.path}: template vertices differ from the checkpoint's")


def _real_charts(model: Any, verts: np.ndarray) -> torch.Tensor:
    """Raw charts W @ verts (B, K, 3, n, n) in metres, on the CPU."""
    from rank3dgan.geometry.torch_ops import sample_charts

    v = torch.from_numpy(verts).to(model.device)
    with torch.no_grad():
        return sample_charts(model.sampling, v, model.chart_size).cpu()


def _pipeline(model: Any, verts: np.ndarray, batch: int) -> np.ndarray:
    """Real meshes through charts -> normalise -> denormalise -> cone-smoothed lift: (N, V, 3)."""
    from rank3dgan.geometry.torch_ops import lift_charts

    out = []
    with torch.no_grad():
        for s in range(0, len(verts), batch):
            x, log_scale = model.charts(torch.from_numpy(verts[s : s + batch]))
            raw = model.normalizer.denormalize(x, log_scale)
            out.append(lift_charts(model.lift, raw).cpu().numpy())
    return np.concatenate(out).astype(np.float32)


def _generate(
    model: Any, z: torch.Tensor, r: torch.Tensor, batch: int
) -> tuple[torch.Tensor, np.ndarray]:
    """Charts (N, K, 3, n, n) on the CPU and meshes (N, V, 3) of G(z, r)."""
    from rank3dgan.geometry.torch_ops import lift_charts

    charts, verts = [], []
    with torch.no_grad():
        for s in range(0, len(z), batch):
            c = model.generate(z[s : s + batch], r[s : s + batch])
            charts.append(c.cpu())
            verts.append(lift_charts(model.lift, c).cpu().numpy())
    return torch.cat(charts), np.concatenate(verts).astype(np.float32)


def _fcn(
    fcn: Any, data_dir: Any, ds: Any, cfg: EvalConfig, device: Any
) -> tuple[ChartFeatureNet, dict]:
    if fcn is None:
        net, summary = train_fcn(data_dir, None, steps=cfg.fcn_steps, device=device)
        info = {"source": f"trained now ({cfg.fcn_steps} steps; quick: pass --fcn FCN.pt from "
                "`rank3dgan train-fcn` for numbers comparable across runs)", **summary}  # fmt: skip
        return net, info
    net = fcn if isinstance(fcn, ChartFeatureNet) else load_fcn(fcn, device)
    k = ds.structure.n_charts if hasattr(ds.structure, "n_charts") else None
    n_verts = net.info.get("num_vertices")
    if (k is not None and net.num_charts != k) or (
        n_verts is not None and n_verts != ds.template_verts.shape[0]
    ):
        raise EvaluationError(
            f"the FCN was trained for {net.num_charts} charts / {n_verts} vertices, the dataset "
            f"has {k} / {ds.template_verts.shape[0]}; train one on this dataset "
            "(`rank3dgan train-fcn`)"
        )
    source = str(fcn) if not isinstance(fcn, ChartFeatureNet) else "given"
    return net, {"source": source, **{k: v for k, v in net.info.items() if k != "path"}}


def _ranking(model: Any, ds: Any, cfg: EvalConfig) -> dict | None:
    if model.num_attributes == 0:
        return None
    p = ds.pairs
    out: dict[str, Any] = {}
    held = p.split == 1
    used = np.unique(np.r_[p.i[held], p.j[held]])
    if len(used) == 0:
        return {"note": "the dataset has no held-out pairs"}
    verts = np.asarray(ds.verts[used], np.float32)
    scores = np.concatenate(
        [
            model.rank(torch.from_numpy(verts[s : s + cfg.batch])).cpu().numpy()
            for s in range(0, len(verts), cfg.batch)
        ]
    )  # (U, A) fmt: skip
    where = {int(m): q for q, m in enumerate(used)}
    qi = np.array([where[int(x)] for x in p.i[held]])
    qj = np.array([where[int(x)] for x in p.j[held]])
    for a, name in enumerate(model.attribute_names):
        if name not in ds.attribute_names:
            out[name] = {"accuracy": None, "note": "attribute not in the dataset"}
            continue
        col = ds.attribute_names.index(name)
        truth = ds.attributes[:, col]
        gaps = np.abs(truth[p.i[held]] - truth[p.j[held]])
        out[name] = ranking_accuracy(
            scores[qi, a], scores[qj, a], p.labels[held, col], gaps, cfg.gap_bins
        )
    accs = [v["accuracy"] for v in out.values() if v.get("accuracy") is not None]
    out["mean"] = float(np.mean(accs)) if accs else None
    return out


def _known_attributes(
    ds: Any, train: np.ndarray, holdout: np.ndarray
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Every finite ground-truth column: the dataset's attributes, then its other parameters."""
    names, cols = [], []
    for a, name in enumerate(ds.attribute_names):
        if np.isfinite(ds.attributes[:, a]).all():
            names.append(name)
            cols.append(ds.attributes[:, a])
    for q, name in enumerate(ds.meta.get("param_names", [])):
        column = ds.params[:, q]
        if name not in names and np.isfinite(column).all() and column.std() > 0:
            names.append(name)
            cols.append(column)
    if not names:
        return [], np.zeros((len(train), 0)), np.zeros((len(holdout), 0))
    table = np.stack(cols, axis=1).astype(np.float64)  # (N, T)
    return names, table[train], table[holdout]


def _up_axis(ds: Any) -> int:
    if str(ds.meta.get("source", "")).startswith("anny"):
        return 2  # anny is Z up
    return int(np.argmax(np.ptp(ds.template_verts, axis=0)))


def _estimator_report(
    ridge: RidgeEstimator | None, verts: np.ndarray, truth: np.ndarray, names: list[str]
) -> dict:
    if ridge is None:
        return {"note": "the dataset has no known attributes to fit a ridge estimator on"}
    pred = ridge.predict(verts)
    out = {"kind": "ridge on pipeline-smoothed real training meshes (template-aligned vertices)"}
    for t, name in enumerate(names):
        err = pred[:, t] - truth[:, t]
        var = truth[:, t].var()
        out[name] = {
            "holdout_rmse": float(np.sqrt((err**2).mean())),
            "holdout_r2": float(1 - (err**2).mean() / var) if var > 0 else None,
            "loo_rmse_train": float(ridge.loo_rmse[t]),
        }
    return out


def _control(
    model, ds, cfg, ridge, names, targets_train, geo_train, closed, up_axis, real_train
) -> dict | None:
    """Per ranked attribute: sweeps of r at M latents, measured by ridge and geometry."""
    if model.num_attributes == 0:
        return None
    from rank3dgan.geometry.torch_ops import lift_charts

    m, k = cfg.sweep_latents, cfg.sweep_steps
    r_values = np.linspace(-1.0, 1.0, k)
    z = model.sample_latents(m, seed=cfg.seed + 1)
    out: dict[str, Any] = {"latents": m, "steps": k}
    for a, name in enumerate(model.attribute_names):
        r = torch.zeros(m, k, model.num_attributes)
        r[:, :, a] = torch.from_numpy(r_values).float()
        zz = z[:, None].expand(m, k, -1).reshape(m * k, -1)
        verts = []
        with torch.no_grad():
            for s in range(0, m * k, cfg.batch):
                c = model.generate(
                    zz[s : s + cfg.batch], r.reshape(m * k, -1)[s : s + cfg.batch].to(model.device)
                )
                verts.append(lift_charts(model.lift, c).cpu().numpy())
        sweep = np.concatenate(verts).reshape(m, k, *verts[0].shape[1:])  # (M, K, V, 3)
        entry: dict[str, Any] = {}
        measured: dict[str, np.ndarray] = {}
        if ridge is not None:
            est = ridge.predict(sweep.reshape(m * k, -1, 3)).reshape(m, k, -1)  # (M, K, T)
            if name in names:
                t_a = names.index(name)
                entry["estimator"] = "ridge"
                entry.update(sweep_spearman(r_values, est[:, :, t_a]))
                entry.update(monotonic_rate(r_values, est[:, :, t_a]))
                entry.update(dynamic_range(est[:, :, t_a], data_spread(targets_train[:, t_a])))
                measured[f"ridge {name}"] = est[:, :, t_a]
            others = {n: est[:, :, t] for t, n in enumerate(names) if n != name}
            entry["leakage"] = leakage(r_values, others)
        geo = geometric_measures(sweep.reshape(m * k, -1, 3), ds.faces, closed, up_axis)
        entry["geometric"] = {}
        for g_name, values in geo.items():
            v = values.reshape(m, k)
            measured[g_name] = v
            res = sweep_spearman(r_values, v)
            entry["geometric"][g_name] = {
                "rho_mean": res["rho_mean"], "rho_sd": res["rho_sd"],
                **monotonic_rate(r_values, v),
                **dynamic_range(v, max(data_spread(geo_train[g_name]), 1e-12)),
            }  # fmt: skip
        entry["geometric_proxy"] = (
            GEOMETRIC_PROXY.get(name) if GEOMETRIC_PROXY.get(name) in geo else None
        )
        near = mesh_distances(sweep.reshape(m * k, -1, 3), real_train).min(axis=1)
        entry["sweep_nearest_real_mm"] = float(near.mean())
        entry["_sweep"] = sweep  # for the report's pictures; removed before JSON
        entry["_measured"] = measured
        out[name] = entry
    return out


def _targets(report: dict) -> dict:
    """DESIGN.md §7 targets next to the measured values (met: True/False/None)."""

    def row(value: float | None, target: float, higher: bool) -> dict:
        met = None if value is None else (value >= target if higher else value <= target)
        return {"value": value, "target": target, "higher_is_better": higher, "met": met}

    out: dict[str, Any] = {}
    rank = report.get("ranking_accuracy") or {}
    out["ranking_accuracy"] = row(rank.get("mean"), TARGETS["ranking_accuracy"], True)
    control = report.get("control") or {}
    for name, entry in control.items():
        if not isinstance(entry, dict):
            continue
        out[f"control_rho[{name}]"] = row(entry.get("rho_mean"), TARGETS["control_rho_cpu"], True)
        lk = entry.get("leakage", {}).get("max")
        out[f"leakage[{name}]"] = row(lk, TARGETS["leakage"], False)
        out[f"dynamic_range[{name}]"] = row(
            entry.get("dynamic_range"), TARGETS["dynamic_range"], True
        )
    out["nearest_real_ratio"] = row(
        report["nearest_real"]["ratio"], TARGETS["nearest_real_ratio"], False
    )
    return out
