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
from rank3dgan.evaluation.estimators import RidgeEstimator, geometric_measures
from rank3dgan.evaluation.fcn import ChartFeatureNet, load_fcn, train_fcn
from rank3dgan.evaluation.frechet import kid, mean_fid
from rank3dgan.evaluation.measures import MEASURE_OF, mesh_measures, slider_effect
from rank3dgan.evaluation.ranking import ranking_accuracy
from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.evaluation.report import strip_private

MM = 1000.0
TARGETS = {  # DESIGN.md §7 (CPU presets)
    "effect_sd": 1.0,
    "leakage_body": 0.1,
    "leakage_face": 0.2,
    "nearest_real_ratio": 1.5,
    "cov": 0.5,
    "one_nna": 0.65,
    "ranking_accuracy": 0.97,
    "reconstruction_mm_body": 15.0,
    # secondary rows
    "control_rho_cpu": 0.9,
    "leakage_rho": 0.3,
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
    from rank3dgan.trained import load_checkpoint

    start = time.perf_counter()
    timings: dict[str, float] = {}
    cfg = config if n_samples is None else EvalConfig(**{**asdict(config), "n_samples": n_samples})
    if cfg.n_samples < 2:
        raise EvaluationError(f"n_samples must be >= 2, got {cfg.n_samples}")
    model = (
        load_checkpoint(checkpoint, device, calibrated=calibrated)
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
    # Generated meshes are compared with real ones that took the same path: G's own vertices
    # (basis output) with the raw meshes, lifted charts with meshes through the same lift.
    exact = getattr(model.generator, "config", None) is not None and (
        getattr(model.generator.config, "output", "charts") == "basis"
    )
    ref_holdout, ref_train = (real_holdout, real_train) if exact else (pipe_holdout, pipe_train)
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
        "calibration": None
        if model.calibration is None
        else {
            "low": model.calibration.low.tolist(),
            "high": model.calibration.high.tolist(),
            "note": "user r in [-1, 1] maps linearly onto G's r in [low, high]",
        },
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
    near_raw = nearest_real(mesh_distances(real_holdout, real_train))
    near_ref = near_raw if exact else near_pipe
    names, targets_train, targets_holdout = _known_attributes(ds, train, holdout)
    closed = ds.structure.kind == "sphere"
    up_axis = _up_axis(ds)
    ridge = RidgeEstimator.fit(ref_train, targets_train, names) if names else None
    report["estimator"] = _estimator_report(ridge, ref_holdout, targets_holdout, names)
    refs = _References(ds, real_train, closed, up_axis, near_ref["mean_mm"], ridge, targets_train)
    report["geometric_real"] = {
        k: {"mean": float(v.mean()), "sd": float(v.std()), "p2": float(np.percentile(v, 2)),
            "p98": float(np.percentile(v, 98))}
        for k, v in refs.train_measures.items()
    }  # fmt: skip
    report["control"] = _control(model, ds, cfg, ridge, names, refs, near_ref["mean_mm"])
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
    report["nearest_real"] = {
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
    timings["distribution"] = time.perf_counter() - t

    # -- encoder round trip ---------------------------------------------------------------
    t = time.perf_counter()
    recon = np.concatenate([
        model.reconstruct(torch.from_numpy(real_holdout[s : s + cfg.batch])).cpu().numpy()
        for s in range(0, len(real_holdout), cfg.batch)
    ])  # fmt: skip
    report["reconstruction_mm"] = float(np.linalg.norm(recon - real_holdout, axis=-1).mean() * MM)
    enc_only = np.concatenate([
        model.meshes(*model.encode(
            torch.from_numpy(real_holdout[s : s + cfg.batch]), refine_steps=0)).cpu().numpy()
        for s in range(0, len(real_holdout), cfg.batch)
    ])  # fmt: skip
    report["reconstruction_encoder_only_mm"] = float(
        np.linalg.norm(enc_only - real_holdout, axis=-1).mean() * MM
    )
    report["pipeline_roundtrip_mm"] = float(
        np.linalg.norm(pipe_holdout - real_holdout, axis=-1).mean() * MM
    )
    timings["reconstruction"] = time.perf_counter() - t

    report["targets"] = _targets(report, closed)
    report["secondary"] = _secondary(report)
    timings["total"] = time.perf_counter() - start
    report["seconds"] = timings
    if out_dir is not None:
        from rank3dgan.evaluation.report import write_report  # imports matplotlib lazily

        extras = {"near_gen": near_gen["values"], "near_pipe": near_ref["values"]}
        report["report"] = str(write_report(report, out_dir, model, ds, cfg, extras))
    return strip_private(report)


# ----------------------------------------------------------------------------------------------
# Helpers


class _References:
    """Real training meshes and their measures, the yardstick of every control number."""

    def __init__(self, ds, train, closed, up_axis, holdout_near_mm, ridge, ridge_truth):
        self.train = train  # (T, V, 3) raw real meshes, for nearest-real distances
        self.closed, self.up_axis = closed, up_axis
        self.holdout_near_mm = float(holdout_near_mm)
        s = ds.structure
        self._landmarks = dict(zip(s.landmark_names, s.landmarks, strict=True))
        self._faces, self._labels, self._parts = ds.faces, ds.part_labels, ds.part_names
        self.train_measures = self.measure(train)
        self.geo_train = geometric_measures(train, ds.faces, closed, up_axis)
        self.ridge_train = ridge.predict(train) if ridge is not None else None
        self.ridge_truth = ridge_truth

    def measure(self, verts: np.ndarray) -> dict[str, np.ndarray]:
        """Independent measures of meshes (N, V, 3) -> name -> (N,)."""
        return mesh_measures(
            verts, self._faces, self.closed, self.up_axis, self._labels, self._parts,
            self._landmarks,
        )  # fmt: skip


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
    charts, verts = [], []
    with torch.no_grad():
        for s in range(0, len(z), batch):
            c, v = model.generate_both(z[s : s + batch], r[s : s + batch])
            charts.append(c.cpu())
            verts.append(v.cpu().numpy())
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


def _control(model, ds, cfg, ridge, names, real, ridge_trusted_ref) -> dict | None:
    """Per ranked attribute: sweeps of r at M latents, measured independently of the critic.

    Args:
        real: the reference sets (``_References``).
        ridge_trusted_ref: held-out real meshes' nearest-real distance (mm) that the sweep's
            is compared with to trust the ridge.
    """
    if model.num_attributes == 0:
        return None
    m, k = cfg.sweep_latents, cfg.sweep_steps
    r_values = np.linspace(-1.0, 1.0, k)
    z = model.sample_latents(m, seed=cfg.seed + 1)
    out: dict[str, Any] = {"latents": m, "steps": k}
    for a, name in enumerate(model.attribute_names):
        r = torch.zeros(m, k, model.num_attributes)
        r[:, :, a] = torch.from_numpy(r_values).float()
        zz = z[:, None].expand(m, k, -1).reshape(m * k, -1)
        _, verts = _generate(model, zz, r.reshape(m * k, -1).to(model.device), cfg.batch)
        sweep = verts.reshape(m, k, *verts.shape[1:])  # (M, K, V, 3)
        flat = sweep.reshape(m * k, -1, 3)
        entry: dict[str, Any] = {}
        near = mesh_distances(flat, real.train).min(axis=1)
        entry["sweep_nearest_real_mm"] = float(near.mean())
        entry["sweep_nearest_real_ratio"] = float(near.mean() / max(real.holdout_near_mm, 1e-12))
        entry["ridge_trusted"] = bool(entry["sweep_nearest_real_mm"] <= 2.0 * ridge_trusted_ref)
        # -- independent measures: geometry, and the ridge where it is trusted ---------------
        measured = {n: v.reshape(m, k) for n, v in real.measure(flat).items()}
        real_measured = dict(real.train_measures)
        est = None
        if ridge is not None:
            est = ridge.predict(flat).reshape(m, k, -1)  # (M, K, T)
            for t, n in enumerate(names):
                measured[f"ridge {n}"] = est[:, :, t]
                real_measured[f"ridge {n}"] = real.ridge_train[:, t]
        target = MEASURE_OF.get(name)
        if target not in measured:
            target = f"ridge {name}" if f"ridge {name}" in measured else None
        entry["effect_measure"] = target
        entry["effect_trusted"] = target is not None and (
            not target.startswith("ridge") or entry["ridge_trusted"]
        )
        if target is not None:
            related = {target, f"ridge {name}", *RELATED.get(target, ())}
            others = {n: v for n, v in measured.items() if n not in related}
            truth = real.ridge_truth[:, names.index(name)] if name in names else None
            slider = slider_effect(
                measured[target], others, real_measured[target],
                {n: real_measured[n] for n in others}, truth,
            )  # fmt: skip
            entry.update(slider)
        # -- secondary: Spearman, monotonic rate, dynamic range ------------------------------
        secondary: dict[str, Any] = {}
        if est is not None and name in names:
            t_a = names.index(name)
            secondary.update(sweep_spearman(r_values, est[:, :, t_a]))
            secondary.update(monotonic_rate(r_values, est[:, :, t_a]))
            secondary.update(dynamic_range(est[:, :, t_a], data_spread(real.ridge_truth[:, t_a])))
            others_rho = {n: est[:, :, t] for t, n in enumerate(names) if n != name}
            secondary["leakage_rho"] = leakage(r_values, others_rho)
        secondary["geometric"] = {}
        for g_name in ("height", "volume", "volume_per_height3"):
            if g_name not in real.geo_train:
                continue
            v = geometric_measures(flat, ds.faces, real.closed, real.up_axis)[g_name].reshape(m, k)
            res = sweep_spearman(r_values, v)
            secondary["geometric"][g_name] = {
                "rho_mean": res["rho_mean"], "rho_sd": res["rho_sd"],
                **monotonic_rate(r_values, v),
                **dynamic_range(v, max(data_spread(real.geo_train[g_name]), 1e-12)),
            }  # fmt: skip
        entry["secondary"] = secondary
        entry["_sweep"] = sweep  # for the report's pictures; removed before JSON
        entry["_measured"] = {n: measured[n] for n in _PLOTTED if n in measured} | (
            {target: measured[target]} if target else {}
        )
        out[name] = entry
    return out


RELATED = {"volume": ("mass", "bmi"), "arm_angle": ("ridge raise.L", "ridge raise.R")}
"""Measures that are functions of a target measure, so not leakage (mass = 980 volume; the
raised-arms angle is made of anny's two arm-raise parameters)."""
_PLOTTED = ("height", "volume", "width", "size")


def _targets(report: dict, closed: bool) -> dict:
    """DESIGN.md §7 targets next to the measured values (met: True/False/None).

    The slider rows come first: effect_sd on an independent (or trusted) measure, the sweep's
    ends inside the real 2nd-98th percentiles, leakage into height (bodies) or face height,
    width and depth (faces), and nearest-real ratios of sweeps and random samples.
    """

    def row(value: float | None, target: float, higher: bool) -> dict:
        met = None if value is None else (value >= target if higher else value <= target)
        return {"value": value, "target": target, "higher_is_better": higher, "met": met}

    out: dict[str, Any] = {}
    leak_limit = TARGETS["leakage_body"] if closed else TARGETS["leakage_face"]
    leak_measures = ("height",) if closed else ("height", "width", "depth")
    control = report.get("control") or {}
    for name, entry in control.items():
        if not isinstance(entry, dict):
            continue
        effect = entry.get("effect_sd") if entry.get("effect_trusted") else None
        out[f"effect_sd[{name}: {entry.get('effect_measure')}]"] = row(
            effect, TARGETS["effect_sd"], True
        )
        ends = entry.get("ends")
        if ends is not None:
            out[f"ends_inside_p2_p98[{name}]"] = {
                "value": ends["inside"], "target": True, "higher_is_better": True,
                "met": bool(ends["inside"]),
            }  # fmt: skip
        for m in leak_measures:
            lk = entry.get("leakage", {}).get(m)
            out[f"leakage[{name} -> {m}]"] = row(lk and lk["leakage"], leak_limit, False)
        out[f"nearest_real_ratio[sweep {name}]"] = row(
            entry.get("sweep_nearest_real_ratio"), TARGETS["nearest_real_ratio"], False
        )
    out["nearest_real_ratio[random]"] = row(
        report["nearest_real"]["ratio"], TARGETS["nearest_real_ratio"], False
    )
    out["cov"] = row(report.get("cov"), TARGETS["cov"], True)
    out["one_nna"] = row(report.get("one_nna"), TARGETS["one_nna"], False)
    rank = report.get("ranking_accuracy") or {}
    out["ranking_accuracy"] = row(rank.get("mean"), TARGETS["ranking_accuracy"], True)
    if closed:
        out["reconstruction_mm"] = row(
            report.get("reconstruction_mm"), TARGETS["reconstruction_mm_body"], False
        )
    return out


def _secondary(report: dict) -> dict:
    """The old control rows (Spearman, dynamic range, |mean rho| leakage): secondary only,
    since a Spearman over a sweep is 1.0 for any monotone drift however small."""

    def row(value: float | None, target: float, higher: bool) -> dict:
        met = None if value is None else (value >= target if higher else value <= target)
        return {"value": value, "target": target, "higher_is_better": higher, "met": met}

    out: dict[str, Any] = {}
    for name, entry in (report.get("control") or {}).items():
        if not isinstance(entry, dict):
            continue
        sec = entry.get("secondary", {})
        out[f"control_rho[{name}]"] = row(sec.get("rho_mean"), TARGETS["control_rho_cpu"], True)
        lk = sec.get("leakage_rho", {}).get("max")
        out[f"leakage_rho[{name}]"] = row(lk, TARGETS["leakage_rho"], False)
        out[f"dynamic_range[{name}]"] = row(sec.get("dynamic_range"), 0.5, True)
    return out
