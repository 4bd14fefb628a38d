"""Evaluate checkpoints with `rank3dgan evaluate` and append one slider-control ablation row
each to ``benchmarks/results/control.jsonl``; ``--table`` rewrites
``benchmarks/results/control.md`` from every row kept there.

    python benchmarks/control_table.py --label "basis:64, 1200 steps" \\
        --command "rank3dgan train --preset cpu-body ..." \\
        --checkpoint runs/body/checkpoint-last.pt --data data/lite3000 --fcn fcn.pt
    python benchmarks/control_table.py --table
    python benchmarks/control_table.py calibration --checkpoint models/body-weight-gender-cpu.pt \\
        --data data/lite-wg [--codes 64 256 1024 --seeds 0 1 2 3 --check 4096]

Prints the row as JSON.

``calibration``: how precisely the quantile calibration places the slider's ends, by the
number of codes. The calibration (``fit_quantile_calibration``) puts the user's r = -1 / +1
where the median score of G(z, r) over ``codes`` latents reaches the real 4th / 96th
percentile score. That median is an estimate: near the ends the real scores are sparse, so a
small error in the median score is a large error in its quantile. For each number of codes and
each seed this fits the calibration and measures, on ``check`` other latents (seed 1000), the
real quantile of the median score at the user's r = -1 and +1. Prints one JSON object: per
attribute and number of codes, those quantiles per seed, their mean absolute error from
0.04 / 0.96, and the fit's seconds. One thread.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from common import RESULTS, append_row, make_parser, read_rows, table_head, table_row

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
        lines += [f"## {data}", "", *table_head(["recipe", *(h for _, h in COLUMNS)])]
        for row in group:
            lines.append(table_row([row["label"], *(_fmt(row.get(k)) for k, _ in COLUMNS)]))
        lines += ["", "Commands:", ""]
        lines += [f"- {row['label']}: `{row['command']}`" for row in group]
        lines.append("")
    notes = RESULTS / "control_notes.md"  # hand-written reading of the table, if any
    if notes.is_file():
        lines += ["", notes.read_text()]
    path = RESULTS / "control.md"
    path.write_text("\n".join(lines))
    return path


def calibration(args: argparse.Namespace) -> dict:
    """Per attribute and number of codes: the real quantiles the calibrated ends land at."""
    import numpy as np
    import torch

    from rank3dgan.data import load_dataset
    from rank3dgan.trained import load_checkpoint
    from rank3dgan.trained.scorer import QUANTILE_ENDS
    from rank3dgan.training.calibration import fit_quantile_calibration
    from rank3dgan.training.slider import dataset_scorer

    torch.set_num_threads(1)
    model = load_checkpoint(args.checkpoint, calibrated=False)
    attributes = model.attribute_names
    scorer = dataset_scorer(load_dataset(args.data), attributes)
    z_check = torch.randn(
        args.check, model.latent_dim, generator=torch.Generator().manual_seed(1000)
    )
    out: dict = {"checkpoint": args.checkpoint, "check_latents": args.check}
    out["attributes"] = {name: {} for name in attributes}
    meshes = model.generator_meshes
    for codes in args.codes:
        rows = {name: {"low": [], "high": [], "seconds": []} for name in attributes}
        for seed in args.seeds:
            t0 = time.perf_counter()
            cal, _ = fit_quantile_calibration(
                meshes, scorer, model.latent_dim, model.device, count=codes,
                seed=seed,
            )  # fmt: skip
            seconds = time.perf_counter() - t0
            for a, name in enumerate(attributes):
                for key, end in (("low", 0), ("high", -1)):
                    r = torch.zeros(args.check, len(attributes))
                    r[:, a] = cal.model[a][end]
                    with torch.no_grad():
                        s = torch.cat([
                            scorer.score(meshes(z_check[i : i + 512], r[i : i + 512]))
                            for i in range(0, args.check, 512)
                        ])  # fmt: skip
                    median = s.median(dim=0).values[None]  # (1, A)
                    rows[name][key].append(float(scorer.quantile_of_score(median)[0, a]))
                rows[name]["seconds"].append(seconds / len(attributes))
        for name in attributes:
            low, high = np.array(rows[name]["low"]), np.array(rows[name]["high"])
            err = np.r_[np.abs(low - QUANTILE_ENDS[0]), np.abs(high - QUANTILE_ENDS[1])]
            out["attributes"][name][str(codes)] = {
                "low_quantile": low.round(4).tolist(),
                "high_quantile": high.round(4).tolist(),
                "mean_abs_error": float(err.mean()),
                "max_abs_error": float(err.max()),
                "seconds_per_attribute": float(np.mean(rows[name]["seconds"])),
            }
    return out


def main() -> None:
    p = make_parser(__doc__)
    p.add_argument("--checkpoint")
    p.add_argument("--data")
    p.add_argument("--fcn")
    p.add_argument("--label")
    p.add_argument("--command", default="")
    p.add_argument("--no-calibration", action="store_true")
    p.add_argument("--out", help="also write the evaluation report here")
    p.add_argument("--table", action="store_true", help="only rewrite control.md")
    p.add_argument("--report", help="make the row from a saved results.json instead")
    sub = p.add_subparsers(dest="part", metavar="{calibration}")
    about = "how precisely the calibration places the slider's ends, by the number of codes"
    c = sub.add_parser("calibration", help=about, description=about)
    c.add_argument("--checkpoint", required=True)
    c.add_argument("--data", required=True, help="the dataset the model was trained on")
    c.add_argument("--codes", type=int, nargs="+", default=[64, 256, 1024])
    c.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    c.add_argument("--check", type=int, default=4096, help="latents of the measurement")
    args = p.parse_args()
    if args.part == "calibration":
        print(json.dumps(calibration(args), indent=1))
        return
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
            append_row(store, row)
            print(json.dumps(row))
    write_table(read_rows(store))


if __name__ == "__main__":
    main()
