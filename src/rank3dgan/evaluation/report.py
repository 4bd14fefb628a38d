"""The evaluation report: ``results.json``, ``report.md`` and its plots (matplotlib, Agg)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from rank3dgan.atomic import atomic_path


def strip_private(report: Any) -> Any:
    """A copy of the report without ``_``-prefixed entries (arrays kept for pictures)."""
    if isinstance(report, dict):
        return {k: strip_private(v) for k, v in report.items() if not str(k).startswith("_")}
    if isinstance(report, list):
        return [strip_private(v) for v in report]
    return report


def _draws(report: dict) -> str:
    """ ", mean ± SD of N draws" for a report with several mean-FID draws (older ones: "")."""
    n = report.get("fid_draws", 1)
    return f", mean ± SD of {n} draws" if n > 1 else ""


def _sd(report: dict, key: str) -> str:
    """ " ± SD" where the report has that SD (older reports do not)."""
    return f" ± {_fmt(report[key])}" if report.get(key) is not None else ""


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if abs(x) < 1e-2 or abs(x) >= 1e4 else f"{x:.{digits}f}"
    return str(x)


def _editing_lines(editing: dict) -> list[str]:
    """The report's editing section (``editing_section``)."""
    if not editing:
        return []
    lines = ["## Editing and transfer (held-out real meshes)", "",
             "| attribute | measure | r* Spearman | r* outside [-1, 1] | round trip mm | "
             "transfer carried: mean (min, max; pairs) | edit --to: mean / max quantile error |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, e in editing.items():
        tr, ed = e["transfer"], e["edit_to"]
        lines.append(
            f"| {name} | {e['measure']} | {_fmt(e['spearman_r'])} | {_fmt(e['r_outside'])} | "
            f"{_fmt(e['roundtrip_mm'])} | {tr['mean']:.0%} ({tr['min']:.0%}, {tr['max']:.0%};"
            f" {tr['pairs']}) | {_fmt(ed['mean_abs_error'])} / {_fmt(ed['max_abs_error'])} |"
        )
    return [*lines, ""]


def _plots(report: dict, out: Path, model: Any, ds: Any) -> dict[str, str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return {}
    files: dict[str, str] = {}
    control = report.get("control") or {}
    r_values = np.linspace(-1, 1, control.get("steps", 2)) if control else None
    for name, entry in control.items():
        if not isinstance(entry, dict) or "_measured" not in entry:
            continue
        series = entry["_measured"]  # name -> (M, K)
        fig, axes = plt.subplots(1, len(series), figsize=(3.2 * len(series), 2.8), squeeze=False)
        for ax, (label, values) in zip(axes[0], series.items(), strict=True):
            ax.plot(r_values, values.T, color="tab:blue", alpha=0.35, lw=1)
            ax.plot(r_values, values.mean(0), color="k", lw=2)
            ax.set_xlabel(f"r[{name}]")
            ax.set_title(label, fontsize=9)
        fig.tight_layout()
        path = out / f"control_{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files[f"control_{name}"] = path.name
    rank = report.get("ranking_accuracy") or {}
    bars = {k: v for k, v in rank.items() if isinstance(v, dict) and v.get("by_gap")}
    if bars:
        fig, ax = plt.subplots(figsize=(4.5, 2.8))
        for name, entry in bars.items():
            mids = [0.5 * (b["gap_low"] + b["gap_high"]) for b in entry["by_gap"]]
            ax.plot(mids, [b["accuracy"] for b in entry["by_gap"]], "o-", label=name)
        ax.set_xlabel("attribute gap |a_i - a_j|")
        ax.set_ylabel("held-out accuracy")
        ax.axhline(0.97, color="gray", ls="--", lw=1)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "ranking_by_gap.png", dpi=90)
        plt.close(fig)
        files["ranking"] = "ranking_by_gap.png"
    near = report.get("_near")
    if near:
        fig, ax = plt.subplots(figsize=(4.5, 2.8))
        top = np.percentile(np.r_[near["near_gen"], near["near_pipe"]], 99)
        bins = np.linspace(0, top, 30)
        ax.hist(near["near_pipe"], bins, alpha=0.6, label="held-out real")
        ax.hist(near["near_gen"], bins, alpha=0.6, label="generated")
        ax.set_xlabel("distance to nearest training mesh (mm)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "nearest_real.png", dpi=90)
        plt.close(fig)
        files["nearest"] = "nearest_real.png"
    return files


def _sweep_pictures(report: dict, out: Path, ds: Any) -> dict[str, str]:
    from rank3dgan.render import render_grid, save_png

    files = {}
    control = report.get("control") or {}
    for name, entry in control.items():
        if not isinstance(entry, dict) or "_sweep" not in entry:
            continue
        sweep = entry["_sweep"]  # (M, K, V, 3)
        rows = min(3, len(sweep))
        cols = np.unique(np.linspace(0, sweep.shape[1] - 1, 5).round().astype(int))
        r_values = np.linspace(-1, 1, sweep.shape[1])
        meshes = [sweep[m, k] for m in range(rows) for k in cols]
        labels = [f"{name}={r_values[k]:+.2f}" for _ in range(rows) for k in cols]
        up = "z" if str(ds.meta.get("source", "")).startswith("anny") else "y"
        image = render_grid(
            meshes, ds.faces, rows=rows, labels=labels, views=("front",), size=128, up_axis=up
        )
        save_png(image, out / f"sweep_{name}.png")
        files[f"sweep_{name}"] = f"sweep_{name}.png"
    return files


def write_report(report: dict, out_dir: str | os.PathLike, model: Any, ds: Any, cfg: Any,
                 extras: dict) -> Path:  # fmt: skip
    """Write ``results.json``, plots and ``report.md`` into ``out_dir``; strips the private
    arrays from ``report`` in place.

    Returns:
        The path of report.md.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report["_near"] = extras
    pictures = {**_plots(report, out, model, ds), **_sweep_pictures(report, out, ds)}
    clean = strip_private(report)
    report.clear()
    report.update(clean)
    with atomic_path(out / "results.json") as tmp:
        tmp.write_text(json.dumps(clean, indent=1) + "\n")
    lines = [
        *_target_lines(clean),
        *_quality_lines(clean, pictures),
        *_editing_lines(clean.get("editing") or {}),
        *_ranking_lines(clean.get("ranking_accuracy"), pictures),
        *_control_lines(clean, pictures),
        *_estimator_lines(clean.get("estimator", {})),
        f"Seconds: {', '.join(f'{k} {v:.1f}' for k, v in clean['seconds'].items())}.",
        "",
    ]
    path = out / "report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path


def _target_lines(clean: dict) -> list[str]:
    """The report's title, what was evaluated, and the targets and secondary rows."""
    lines = [
        "# Evaluation report",
        "",
        f"Checkpoint `{clean.get('checkpoint')}` (step {clean['step']}), data `{clean['data']}`.",
        f"Generated {clean['counts']['generated']} meshes; {clean['counts']['holdout']} held-out "
        f"and {clean['counts']['train_reference']} training reference meshes.",
        "",
        "## Targets (docs/targets.md)",
        "",
        "| metric | value | target | met |",
        "|---|---|---|---|",
    ]
    for key, row in clean["targets"].items():
        op = "≥" if row["higher_is_better"] else "≤"
        target = f"{op} {row['target']}"
        if isinstance(row["target"], bool):
            target = _fmt(row["target"])  # a yes/no target (the sweep's ends inside the data)
        lines.append(f"| {key} | {_fmt(row['value'])} | {target} | {_fmt(row['met'])} |")
    notes = [e["effect_note"] for e in (clean.get("control") or {}).values()
             if isinstance(e, dict) and e.get("effect_note")]  # fmt: skip
    lines += ["", *(f"- {note}" for note in notes)] if notes else []
    if clean.get("secondary"):
        lines += ["", "Secondary rows (not evidence of control on their own):", "",
                  "| metric | value | target | met |", "|---|---|---|---|"]  # fmt: skip
        for key, row in clean["secondary"].items():
            op = "≥" if row["higher_is_better"] else "≤"
            lines.append(
                f"| {key} | {_fmt(row['value'])} | {op} {row['target']} | {_fmt(row['met'])} |"
            )
    return lines


def _quality_lines(clean: dict, pictures: dict[str, str]) -> list[str]:
    """The quality and distribution table, the FCN line and the nearest-real picture."""
    kid_g, kid_f = clean["kid"], clean["kid_real_floor"]
    lines = [
        "",
        "## Quality and distribution",
        "",
        "| metric | generated | real floor |",
        "|---|---|---|",
        f"| mean-FID (matched sizes{_draws(clean)}) | {_fmt(clean['mean_fid_matched'])}"
        f"{_sd(clean, 'mean_fid_matched_sd')} | {_fmt(clean['mean_fid_real_floor'])}"
        f"{_sd(clean, 'mean_fid_real_floor_sd')} |",
        f"| mean-FID (all) | {_fmt(clean['mean_fid'])} | |",
        f"| KID ± s.e. | {_fmt(kid_g['kid'])} ± {_fmt(kid_g['kid_se'])} | "
        f"{_fmt(kid_f['kid'])} ± {_fmt(kid_f['kid_se'])} |",
        f"| MMD (mm) | {_fmt(clean['mmd_mm'])} | |",
        f"| COV | {_fmt(clean['cov'])} | |",
        f"| 1-NNA (ideal 0.5) | {_fmt(clean['one_nna'])} | |",
        f"| nearest training mesh (mm) | {_fmt(clean['nearest_real']['generated_mm'])} | "
        f"{_fmt(clean['nearest_real']['holdout_pipeline_mm'])} (held-out through the pipeline; raw "
        f"{_fmt(clean['nearest_real']['holdout_raw_mm'])}) |",
        f"| encoder round trip G(E(x)) (mm) | {_fmt(clean['reconstruction_mm'])} | "
        f"{_fmt(clean['pipeline_roundtrip_mm'])} (charts → mesh alone) |",
        "",
        f"FCN: {clean['fcn'].get('source')}; held-out pixel accuracy "
        f"{_fmt(clean['fcn'].get('pixel_accuracy'))}, mean IoU "
        f"{_fmt(clean['fcn'].get('mean_iou'))}.",
        "",
    ]
    if "nearest" in pictures:
        lines += [f"![nearest real]({pictures['nearest']})", ""]
    return lines


def _ranking_lines(rank: dict | None, pictures: dict[str, str]) -> list[str]:
    """The ranking section: held-out accuracy per attribute, by attribute gap."""
    if not rank:
        return []
    lines = ["## Ranking accuracy (critic rank head, held-out real pairs)", ""]
    for name, entry in rank.items():
        if isinstance(entry, dict):
            bins = ", ".join(
                f"[{b['gap_low']:.2f}, {b['gap_high']:.2f}]: {_fmt(b['accuracy'])} ({b['pairs']})"
                for b in entry.get("by_gap", [])
            )
            lines.append(
                f"- {name}: {_fmt(entry.get('accuracy'))} on {entry.get('pairs')} pairs; "
                f"by gap {bins}"
            )
    lines.append("")
    if "ranking" in pictures:
        lines += [f"![ranking by gap]({pictures['ranking']})", ""]
    return lines


def _control_lines(clean: dict, pictures: dict[str, str]) -> list[str]:
    """The attribute control section: how it was measured, then one block per attribute."""
    control = clean.get("control")
    if not control:
        return []
    cal = clean.get("calibration")
    lines = [
        "## Attribute control",
        "",
        f"{control['latents']} latents, r from -1 to 1 in {control['steps']} steps "
        "(other r = 0)"
        + (
            f"; slider calibration on (user r ±1 -> G's r {cal['low']} … {cal['high']})"
            if cal
            else "; no slider calibration"
        )
        + ". Effect = mean over latents of the measure's change from r = -1 to +1 in real "
        "SDs; leakage into j = (E|Δj|/σj) ÷ (E|Δtarget|/σtarget); excess = what moves "
        "beyond the real data's own slope of j on the target.",
        "",
    ]
    for name, entry in control.items():
        if isinstance(entry, dict):
            lines += _attribute_lines(name, entry, pictures)
    return lines


def _attribute_lines(name: str, entry: dict, pictures: dict[str, str]) -> list[str]:
    """One attribute's control block: effect, ends and leakage table, the ridge warning, the
    secondary rows and its pictures."""
    near = _fmt(entry["sweep_nearest_real_mm"])
    ratio = _fmt(entry["sweep_nearest_real_ratio"])
    lines: list[str] = []
    if entry.get("effect_measure"):
        ends = entry["ends"]
        lines += [
            f"**{name}**: effect {_fmt(entry['effect_sd'])} SD of "
            f"`{entry['effect_measure']}` (trusted: {entry['effect_trusted']}); ends "
            f"{_fmt(ends['low_end_median'])} … {_fmt(ends['high_end_median'])} against "
            f"the real 2nd–98th percentiles {_fmt(ends['real_p2'])} … "
            f"{_fmt(ends['real_p98'])} ({_fmt(ends['low_end_below_p2'])} of the low ends "
            f"below, {_fmt(ends['high_end_above_p98'])} of the high ends above); sweep "
            f"meshes {near} mm from the nearest training mesh ({ratio}× held-out).",
            "",
            "| measure | Δ (SD) | leakage | real slope | excess |",
            "|---|---|---|---|---|",
        ]
        leaks = sorted(entry["leakage"].items(), key=lambda kv: -kv[1]["leakage"])
        lines += [
            f"| {k} | {_fmt(v['effect_sd'])} | {_fmt(v['leakage'])} | "
            f"{_fmt(v['real_slope'])} | {_fmt(v['leakage_excess'])} |"
            for k, v in leaks
        ]
        lines.append("")
    else:
        lines += [f"**{name}**: no independent measure; sweep meshes {near} mm.", ""]
    if not entry.get("ridge_trusted", True):
        lines += [
            f"Ridge numbers for {name} are not trustworthy: the sweep meshes are "
            f"{ratio}× further from the nearest training mesh than held-out real "
            "meshes are, and a linear estimator extrapolates off the data.",
            "",
        ]
    lines += _secondary_lines(name, entry.get("secondary", {}))
    for key in (f"control_{name}", f"sweep_{name}"):
        if key in pictures:
            lines += [f"![{key}]({pictures[key]})", ""]
    return lines


def _secondary_lines(name: str, sec: dict) -> list[str]:
    """An attribute's secondary (Spearman) rows: the ridge estimator's and each measure's."""
    rows = []
    if "rho_mean" in sec:
        rows.append(
            f"| ridge | {_fmt(sec['rho_mean'])} ± {_fmt(sec['rho_sd'])} | "
            f"{_fmt(sec['monotonic_rate'])} | {_fmt(sec['dynamic_range'])} |"
        )
    rows += [
        f"| {g_name} | {_fmt(g['rho_mean'])} ± {_fmt(g['rho_sd'])} | "
        f"{_fmt(g['monotonic_rate'])} | {_fmt(g['dynamic_range'])} |"
        for g_name, g in sec.get("geometric", {}).items()
    ]
    if not rows:
        return []
    return [
        f"Secondary (blind to size: a Spearman is 1.0 for any monotone drift), {name}:",
        "",
        "| measure | rho mean ± sd | monotonic steps | dynamic range |",
        "|---|---|---|---|",
        *rows,
        "",
    ]


def _estimator_lines(est: dict) -> list[str]:
    """The estimator check: the ridge estimator's RMSE and R² on held-out real meshes."""
    rows = [(k, v) for k, v in est.items() if isinstance(v, dict)]
    if not rows:
        return []
    lines = ["## Estimator check (held-out real meshes through the pipeline)", "",
             "| attribute | RMSE | R² |", "|---|---|---|"]  # fmt: skip
    lines += [f"| {k} | {_fmt(v['holdout_rmse'])} | {_fmt(v['holdout_r2'])} |" for k, v in rows]
    lines.append("")
    return lines
