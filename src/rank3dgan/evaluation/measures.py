"""Independent measures of meshes and the slider effect and leakage built on them (targets:
docs/targets.md).

An *effect* is the change of an attribute's measure from r = -1 to r = +1, averaged over
latents, in standard deviations of real meshes. *Leakage* into another measure j is
(E_z |Delta a_j| / sigma_j) / (E_z |Delta a_t| / sigma_t): how much j moves, in its own real
spread, per unit of the target's movement. Unlike a Spearman over a sweep, both see size.

Measures are template-free where they can be (extents, volume, part sizes) and never use the
model's own critic.
"""

from __future__ import annotations

import numpy as np

from rank3dgan.evaluation.estimators import mesh_volume
from rank3dgan.evaluation.registry import EvaluationError, register_metric

BODY_DENSITY = 980.0
"""kg / m^3, for mass = density x volume (anny's Anthropometry uses the same figure)."""

MEASURE_OF = {"weight": "volume", "height": "height", "raised_arms": "arm_angle"}
"""The independent measure that should follow an attribute, where a geometric one exists;
other attributes use the ridge estimator (``ridge <name>``) when it is trusted."""


def mesh_measures(
    verts: np.ndarray,
    faces: np.ndarray,
    closed: bool,
    up_axis: int = 2,
    part_labels: np.ndarray | None = None,
    part_names: tuple[str, ...] = (),
    landmarks: dict[str, int] | None = None,
) -> dict[str, np.ndarray]:
    """Geometric measures of meshes in metres (volume in litres, angles in degrees).

    Args:
        verts: (N, V, 3).
        faces: (F, 3).
        closed: whether the surface is closed (volume, mass and BMI only then).
        up_axis: the up axis; "width" is the next axis, "depth" the one after.
        part_labels: (V,) part label per vertex, for "part_size <name>" (RMS radius of the
            part's vertices about their centroid).
        part_names: names of the labels.
        landmarks: landmark name -> vertex id; with hand tips, shoulders, wrists and the neck,
            adds "arm_angle" (the raised-arms attribute) and "arm_length" (the landmark path
            shoulder -> elbow -> wrist, averaged over both arms).

    Returns:
        name -> (N,) values: height, width, depth, size (RMS radius of all vertices), and the
        optional ones above.
    """
    v = np.asarray(verts, dtype=np.float64)
    if v.ndim != 3 or v.shape[-1] != 3:
        raise EvaluationError(f"mesh measures need verts (N, V, 3), got {v.shape}")
    ext = v.max(axis=1) - v.min(axis=1)  # (N, 3)
    out = {
        "height": ext[:, up_axis],
        "width": ext[:, (up_axis + 1) % 3],
        "depth": ext[:, (up_axis + 2) % 3],
        "size": _rms_radius(v),
    }
    if closed:
        vol = mesh_volume(v, faces)  # m^3
        out["volume"] = vol * 1000.0
        out["mass"] = vol * BODY_DENSITY
        out["bmi"] = out["mass"] / np.maximum(out["height"], 1e-9) ** 2
    if part_labels is not None:
        labels = np.asarray(part_labels)
        for q, name in enumerate(part_names):
            idx = np.flatnonzero(labels == q)
            if len(idx) >= 3:
                out[f"part_size {name}"] = _rms_radius(v[:, idx])
    lm = landmarks or {}
    if all(k in lm for k in ("hand_tip.L", "hand_tip.R", "neck_back")):
        from rank3dgan.data.anny_body import raised_arms_angle

        tips = (lm["hand_tip.L"], lm["hand_tip.R"])
        out["arm_angle"] = raised_arms_angle(v, tips, lm["neck_back"])
    if all(k in lm for k in ("shoulder.L", "shoulder.R", "wrist.L", "wrist.R")):
        out["arm_length"] = np.mean([_arm_path(v, lm, side) for side in "LR"], axis=0)
    return out


def _arm_path(v: np.ndarray, lm: dict[str, int], side: str) -> np.ndarray:
    """(N,) length of the landmark path shoulder -> elbow -> wrist of one arm (metres); the
    straight shoulder-wrist distance when the structure has no elbow.

    A rigid rotation of the arm about the shoulder keeps the path; a linear blend of two poses
    shortens it (the elbow and wrist move along chords), which the arm-length slope
    measures.
    """
    stops = [f"shoulder.{side}", f"elbow.{side}", f"wrist.{side}"]
    stops = [s for s in stops if s in lm]
    pts = v[:, [lm[s] for s in stops]]  # (N, 2 or 3, 3)
    return np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(axis=1)


def _rms_radius(v: np.ndarray) -> np.ndarray:
    """(N, V, 3) -> (N,) RMS distance of the vertices from their centroid."""
    c = v - v.mean(axis=1, keepdims=True)
    return np.sqrt((c**2).sum(-1).mean(-1))


@register_metric
def slider_effect(
    target: np.ndarray,
    others: dict[str, np.ndarray],
    real_target: np.ndarray,
    real_others: dict[str, np.ndarray],
    real_attribute: np.ndarray | None = None,
) -> dict:
    """Effect of a slider on its measure and leakage into the others, in real SDs.

    Args:
        target: the attribute's measure along sweeps, (M, K); column 0 is r = -1, K - 1 is +1.
        others: other measures along the same sweeps, name -> (M, K).
        real_target: the same measure on real meshes, (N,).
        real_others: the other measures on the same real meshes, name -> (N,).
        real_attribute: the attribute's ground truth on the same real meshes, (N,), when
            known. The real slope is then taken along the attribute: (slope of j on it) /
            (slope of the target measure on it), what j moves per SD of the target when the
            real attribute changes (volume also grows with height, but weight does not change
            height). Without it, the slope of j on the target measure itself.

    Returns:
        ``effect_sd`` (signed mean Delta / sigma), ``effect_abs_sd`` (mean |Delta| / sigma),
        ``sigma``; the sweep's ends against the real 2nd and 98th percentiles
        (``ends``); and per other measure ``leakage`` (as the module says), ``real_slope``
        (how far the standardised measure moves per SD of the target over real meshes; see
        ``real_attribute``) and ``leakage_excess`` (|mean Delta_j / sigma_j - slope *
        effect_sd| / |effect_sd|: what the sweep moves beyond what real data move together);
        ``max_leakage`` and ``max_leakage_excess`` over the others.
    """
    t = np.asarray(target, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] < 2:
        raise EvaluationError(f"sweep measures must be (M, K) with K >= 2, got {t.shape}")
    real_t = np.asarray(real_target, dtype=np.float64)
    sigma = float(real_t.std())
    if not sigma > 0:
        raise EvaluationError("the real meshes' target measure has no spread")
    delta = t[:, -1] - t[:, 0]  # (M,)
    effect = float(delta.mean() / sigma)
    effect_abs = float(np.abs(delta).mean() / sigma)
    p2, p98 = np.percentile(real_t, [2.0, 98.0])
    lo_end, hi_end = (t[:, 0], t[:, -1]) if effect >= 0 else (t[:, -1], t[:, 0])
    out: dict = {
        "effect_sd": effect,
        "effect_abs_sd": effect_abs,
        "sigma": sigma,
        "ends": {
            "real_p2": float(p2),
            "real_p98": float(p98),
            "low_end_median": float(np.median(lo_end)),
            "high_end_median": float(np.median(hi_end)),
            "low_end_below_p2": float((lo_end < p2).mean()),
            "high_end_above_p98": float((hi_end > p98).mean()),
            "inside": bool(np.median(lo_end) >= p2 and np.median(hi_end) <= p98),
        },
        "leakage": {},
    }
    zt = (real_t - real_t.mean()) / sigma
    along = zt
    if real_attribute is not None:
        att = np.asarray(real_attribute, dtype=np.float64)
        if att.std() > 0:
            along = (att - att.mean()) / att.std()
    slope_t = float(zt @ along / len(zt))
    for name, values in others.items():
        v = np.asarray(values, dtype=np.float64)
        real_j = np.asarray(real_others[name], dtype=np.float64)
        s_j = float(real_j.std())
        if not s_j > 0 or v.shape != t.shape:
            continue
        d_j = v[:, -1] - v[:, 0]
        slope = float(((real_j - real_j.mean()) / s_j) @ along / len(zt)) / (
            slope_t if abs(slope_t) > 1e-12 else 1.0
        )
        leak = float(np.abs(d_j).mean() / s_j / max(effect_abs, 1e-12))
        excess = float(abs(d_j.mean() / s_j - slope * effect) / max(abs(effect), 1e-12))
        out["leakage"][name] = {
            "leakage": leak,
            "effect_sd": float(d_j.mean() / s_j),
            "real_slope": slope,
            "leakage_excess": excess,
        }
    values = out["leakage"].values()
    out["max_leakage"] = max((x["leakage"] for x in values), default=0.0)
    out["max_leakage_excess"] = max((x["leakage_excess"] for x in values), default=0.0)
    return out
