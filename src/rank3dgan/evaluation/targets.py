"""The targets of docs/targets.md and the report's rows that set each measured value beside its
target (``targets`` for the slider, distribution and ranking numbers; ``secondary`` for the old
Spearman-based control rows)."""

from __future__ import annotations

from typing import Any

TARGETS = {  # docs/targets.md (CPU presets)
    "effect_sd": 1.0,
    "leakage_body": 0.1,
    "leakage_face": 0.2,
    "nearest_real_ratio": 1.5,
    "cov": 0.5,
    "one_nna": 0.65,
    "ranking_accuracy": 0.97,
    "reconstruction_mm_body": 15.0,
    # editing and transfer
    "editing_spearman": 0.95,
    "transfer_low": 0.9,
    "transfer_high": 1.1,
    "transfer_min": 0.75,
    "edit_to_error": 0.1,
    "editing_roundtrip_mm_body": 10.0,
    # secondary rows
    "control_rho_cpu": 0.9,
    "leakage_rho": 0.3,
}


def _row(value: float | None, target: float, higher: bool) -> dict:
    met = None if value is None else (value >= target if higher else value <= target)
    return {"value": value, "target": target, "higher_is_better": higher, "met": met}


def target_rows(report: dict, closed: bool) -> dict:
    """The docs/targets.md targets next to the measured values (met: True/False/None).

    The slider rows come first: effect_sd on an independent (or trusted) measure, the sweep's
    ends inside the real 2nd-98th percentiles, leakage into height (bodies) or face height,
    width and depth (faces), and nearest-real ratios of sweeps and random samples.

    Args:
        report: the evaluation report so far (``control``, ``nearest_real``, ``cov``, ...).
        closed: whether the meshes are closed (bodies), which picks the leakage limit and
            measures and adds the reconstruction row.

    Returns:
        Row name -> ``{"value", "target", "higher_is_better", "met"}``.
    """
    out: dict[str, Any] = {}
    leak_limit = TARGETS["leakage_body"] if closed else TARGETS["leakage_face"]
    leak_measures = ("height",) if closed else ("height", "width", "depth")
    control = report.get("control") or {}
    for name, entry in control.items():
        if not isinstance(entry, dict):
            continue
        effect = entry.get("effect_sd") if entry.get("effect_trusted") else None
        out[f"effect_sd[{name}: {entry.get('effect_measure')}]"] = _row(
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
            out[f"leakage[{name} -> {m}]"] = _row(lk and lk["leakage"], leak_limit, False)
        out[f"nearest_real_ratio[sweep {name}]"] = _row(
            entry.get("sweep_nearest_real_ratio"), TARGETS["nearest_real_ratio"], False
        )
    out["nearest_real_ratio[random]"] = _row(
        report["nearest_real"]["ratio"], TARGETS["nearest_real_ratio"], False
    )
    out["cov"] = _row(report.get("cov"), TARGETS["cov"], True)
    out["one_nna"] = _row(report.get("one_nna"), TARGETS["one_nna"], False)
    rank = report.get("ranking_accuracy") or {}
    out["ranking_accuracy"] = _row(rank.get("mean"), TARGETS["ranking_accuracy"], True)
    for name, entry in (report.get("editing") or {}).items():
        out[f"editing_spearman[{name}]"] = _row(
            entry["spearman_r"], TARGETS["editing_spearman"], True
        )
        tr = entry["transfer"]
        band = TARGETS["transfer_low"] <= tr["mean"] <= TARGETS["transfer_high"]
        out[f"transfer_mean[{name}]"] = {
            "value": tr["mean"], "target": [TARGETS["transfer_low"], TARGETS["transfer_high"]],
            "higher_is_better": None, "met": bool(band),
        }  # fmt: skip
        out[f"transfer_min[{name}]"] = _row(tr["min"], TARGETS["transfer_min"], True)
        out[f"edit_to_error[{name}]"] = _row(
            entry["edit_to"]["mean_abs_error"], TARGETS["edit_to_error"], False
        )
        if closed:
            out[f"editing_roundtrip_mm[{name}]"] = _row(
                entry["roundtrip_mm"], TARGETS["editing_roundtrip_mm_body"], False
            )
    if closed:
        out["reconstruction_mm"] = _row(
            report.get("reconstruction_mm"), TARGETS["reconstruction_mm_body"], False
        )
    return out


def secondary_rows(report: dict) -> dict:
    """The old control rows (Spearman, dynamic range, |mean rho| leakage): secondary only,
    since a Spearman over a sweep is 1.0 for any monotone drift however small.

    Args:
        report: the evaluation report so far (its ``control`` entries' ``secondary``).

    Returns:
        Row name -> ``{"value", "target", "higher_is_better", "met"}``.
    """
    out: dict[str, Any] = {}
    for name, entry in (report.get("control") or {}).items():
        if not isinstance(entry, dict):
            continue
        sec = entry.get("secondary", {})
        out[f"control_rho[{name}]"] = _row(sec.get("rho_mean"), TARGETS["control_rho_cpu"], True)
        lk = sec.get("leakage_rho", {}).get("max")
        out[f"leakage_rho[{name}]"] = _row(lk, TARGETS["leakage_rho"], False)
        out[f"dynamic_range[{name}]"] = _row(sec.get("dynamic_range"), 0.5, True)
    return out
