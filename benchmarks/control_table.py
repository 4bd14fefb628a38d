"""Evaluate checkpoints with `rank3dgan evaluate` and append one ablation row each to
``benchmarks/results/control.jsonl``; ``--table`` rewrites ``benchmarks/results/control.md``
from every row kept there (control issue).

    python benchmarks/control_table.py --label "basis:64, 1200 steps" \\
        --command "rank3dgan train --preset cpu-body ..." \\
        --checkpoint runs/body/checkpoint-last.pt --data data/lite3000 --fcn fcn.pt
    python benchmarks/control_table.py --table

Prints the row as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
COLUMNS = (
    ("step", "steps"),
    ("calibrated", "calibrated"),
    ("effect_sd", "effect (SD)"),
    ("effect_trusted", "trusted"),
    ("ends_inside", "ends in p2–p98"),
    ("low_end_below_p2", "low ends < p2"),
    ("leak_height", "leak height"),
    ("leak_max", "leak max (measure)"),
    ("excess_max", "excess max (measure)"),
    ("sweep_ratio", "nearest real, sweep ×"),
    ("random_ratio", "nearest real, random ×"),
    ("cov", "COV"),
    ("one_nna", "1-NNA"),
    ("rank_acc", "rank acc"),
    ("mean_fid", "mean-FID"),
    ("reconstruction_mm", "G(E(x)) mm"),
)


def row_of(report: dict, label: str, command: str, calibrated: bool, name: str) -> dict:
    """The ablation row of one ranked attribute of an evaluation report."""
    c = report["control"][name]
    leaks = c.get("leakage", {})
    worst = max(leaks.items(), key=lambda kv: kv[1]["leakage"], default=(None, {}))
    ex = max(leaks.items(), key=lambda kv: kv[1]["leakage_excess"], default=(None, {}))
    return {
        "label": label,
        "command": command,
        "data": report["data"],
        "attribute": name,
        "step": report["step"],
        "calibrated": calibrated and report.get("calibration") is not None,
        "effect_measure": c.get("effect_measure"),
        "effect_sd": c.get("effect_sd"),
        "effect_trusted": c.get("effect_trusted"),
        "ends_inside": c.get("ends", {}).get("inside"),
        "low_end_below_p2": c.get("ends", {}).get("low_end_below_p2"),
        "leak_height": leaks.get("height", {}).get("leakage"),
        "leak_max": f"{worst[1].get('leakage', float('nan')):.2f} ({worst[0]})",
        "sweep_ratio": c["sweep_nearest_real_ratio"],
        "random_ratio": report["nearest_real"]["ratio"],
        "cov": report["cov"],
        "one_nna": report["one_nna"],
        "rank_acc": (report.get("ranking_accuracy") or {}).get("mean"),
        "mean_fid": report["mean_fid_matched"],
        "mean_fid_floor": report["mean_fid_real_floor"],
        "reconstruction_mm": report["reconstruction_mm"],
        "excess_max": f"{ex[1].get('leakage_excess', float('nan')):.2f} ({ex[0]})",
        "leakage": {k: round(v["leakage"], 3) for k, v in leaks.items()},
        "leakage_excess": {k: round(v["leakage_excess"], 3) for k, v in leaks.items()},
    }


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.2f}" if abs(v) < 100 else f"{v:.0f}"
    return "—" if v is None else str(v)


def write_table(rows: list[dict]) -> Path:
    lines = [
        "# Slider control ablation (control issue)",
        "",
        "Every row: `rank3dgan evaluate` (16 latents × 9 r steps, 256 samples, the dataset's "
        "chart FCN), seed 0. Effect = mean Δ of the attribute's measure from r = −1 to +1 in "
        "real SDs (body weight: volume; faces: ridge, when trusted); leakage = (E|Δj|/σj) ÷ "
        "(E|Δt|/σt); nearest real as a ratio to held-out real meshes. Commands are below the "
        "table. Rows come from `benchmarks/control_table.py`.",
        "",
    ]
    by_data: dict[str, list[dict]] = {}
    for row in rows:
        by_data.setdefault(f"{row['data']} ({row['attribute']})", []).append(row)
    for data, group in by_data.items():
        lines += [f"## {data}", "", "| recipe | " + " | ".join(h for _, h in COLUMNS) + " |",
                  "|---" * (len(COLUMNS) + 1) + "|"]  # fmt: skip
        for row in group:
            lines.append(
                f"| {row['label']} | " + " | ".join(_fmt(row.get(k)) for k, _ in COLUMNS) + " |"
            )
        lines += ["", "Commands:", ""]
        lines += [f"- {row['label']}: `{row['command']}`" for row in group]
        lines.append("")
    notes = RESULTS / "control_notes.md"  # hand-written reading of the table, if any
    if notes.is_file():
        lines += ["", notes.read_text()]
    path = RESULTS / "control.md"
    path.write_text("\n".join(lines))
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint")
    p.add_argument("--data")
    p.add_argument("--fcn")
    p.add_argument("--label")
    p.add_argument("--command", default="")
    p.add_argument("--no-calibration", action="store_true")
    p.add_argument("--out", help="also write the evaluation report here")
    p.add_argument("--table", action="store_true", help="only rewrite control.md")
    p.add_argument("--report", help="make the row from a saved results.json instead")
    args = p.parse_args()
    RESULTS.mkdir(exist_ok=True)
    store = RESULTS / "control.jsonl"
    if not args.table:
        if args.report:
            report = json.loads(Path(args.report).read_text())
        else:
            from rank3dgan.evaluation import evaluate

            report = evaluate(args.checkpoint, args.data, fcn=args.fcn, out_dir=args.out,
                              calibrated=not args.no_calibration)  # fmt: skip
        for name in report["attributes"]:
            row = row_of(report, args.label, args.command, not args.no_calibration, name)
            row["eval_seconds"] = report["seconds"]["total"]
            with open(store, "a") as f:
                f.write(json.dumps(row) + "\n")
            print(json.dumps(row))
    rows = [json.loads(x) for x in store.read_text().splitlines()] if store.exists() else []
    write_table(rows)


if __name__ == "__main__":
    main()
