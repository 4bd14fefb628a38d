"""The slider-control section of ``evaluate`` (docs/evaluation.md): sweeps of each attribute's r
at fixed latents, measured independently of the critic (geometry, and the ridge estimator where
it is trusted) as effect and leakage against real training meshes, with the Spearman rows as
secondary; and the reference measures that yardstick rests on.

    names, truth_train, truth_holdout = known_attributes(ds, train, holdout)
    refs = References(ds, real_train, closed, up, holdout_near_mm, ridge, truth_train)
    report["control"] = control_report(model, ds, cfg, ridge, names, refs, holdout_near_mm)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.config import EvalConfig
from rank3dgan.evaluation.control import (
    data_spread,
    dynamic_range,
    leakage,
    monotonic_rate,
    sweep_spearman,
)
from rank3dgan.evaluation.distribution import mesh_distances
from rank3dgan.evaluation.estimators import RidgeEstimator, geometric_measures
from rank3dgan.evaluation.measures import MEASURE_OF, mesh_measures, slider_effect
from rank3dgan.evaluation.mesh_sets import generate

RELATED = {"volume": ("mass", "bmi"), "arm_angle": ("ridge raise.L", "ridge raise.R")}
"""Measures that are functions of a target measure, so not leakage (mass = 980 volume; the
raised-arms angle is made of anny's two arm-raise parameters)."""
_PLOTTED = ("height", "volume", "width", "size")


class References:
    """Real training meshes and their measures, the yardstick of every control number.

    Args:
        ds: the dataset (faces, part labels, landmarks).
        train: (T, V, 3) raw real training meshes, for nearest-real distances.
        closed: whether the meshes are closed (volumes exist).
        up_axis: the up axis of the meshes.
        holdout_near_mm: held-out real meshes' mean nearest-real distance (mm).
        ridge: the ridge estimator fitted on the training meshes, or None.
        ridge_truth: (T, A) ground truth of the ridge's attributes on the training meshes.
    """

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


def known_attributes(
    ds: Any, train: np.ndarray, holdout: np.ndarray
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Every finite ground-truth column: the dataset's attributes, then its other parameters.

    Args:
        ds: the dataset.
        train, holdout: mesh indices of the two sets, (T,) and (H,).

    Returns:
        ``(names, truth_train (T, A), truth_holdout (H, A))``; A = 0 without any.
    """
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


def estimator_report(
    ridge: RidgeEstimator | None, verts: np.ndarray, truth: np.ndarray, names: list[str]
) -> dict:
    """How well the ridge estimator predicts held-out ground truth (the report's ``estimator``).

    Args:
        ridge: the fitted estimator, or None when the dataset has no known attributes.
        verts: (H, V, 3) held-out meshes, as the ridge was fitted on them.
        truth: (H, A) their ground truth, columns in the order of ``names``.
        names: the estimator's attributes.

    Returns:
        ``kind`` and per attribute ``holdout_rmse``, ``holdout_r2`` and ``loo_rmse_train``; a
        note without an estimator.
    """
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


NO_MEASURE = (
    "{name} has no measure: the dataset holds no ground truth for it (an attribute made from "
    "people's answers) and no geometric measure is tied to it; judge its slider on a quantity "
    "you know (benchmarks/labels.py sliders)"
)
"""The report's note on an attribute without an effect row."""


def control_report(
    model: Any,
    ds: Any,
    cfg: EvalConfig,
    ridge: RidgeEstimator | None,
    names: list[str],
    real: References,
    ridge_trusted_ref: float,
) -> dict | None:
    """Per ranked attribute: sweeps of r at M latents, measured independently of the critic.

    Args:
        model: a loaded ``TrainedModel``.
        ds: its dataset.
        cfg: sizes and seeds (``sweep_latents`` M, ``sweep_steps`` K).
        ridge: the ridge estimator, or None.
        names: the ridge's attributes (``known_attributes``).
        real: the reference sets (``References``).
        ridge_trusted_ref: held-out real meshes' nearest-real distance (mm) that the sweep's
            is compared with to trust the ridge.

    Returns:
        None for a model without attributes; else ``latents``, ``steps`` and per attribute its
        effect, leakage, nearest-real and ``secondary`` entries (``_sweep`` and ``_measured``
        arrays for the report's pictures, removed before JSON).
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
        _, verts = generate(model, zz, r.reshape(m * k, -1).to(model.device), cfg.batch)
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
        if target is None:
            entry["effect_note"] = NO_MEASURE.format(name=name)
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
