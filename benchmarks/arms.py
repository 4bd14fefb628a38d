"""The raised-arms table: one JSON row per checkpoint in results/arms.jsonl.

Per system, on anny-arms (lite): COV / 1-NNA and the nearest-real ratio of 300 random samples
against 300 held-out meshes (per-vertex), and for the raised-arms sweep (64 codes x 7 values of
r; ``--sweeps``): the arm-angle effect in real SDs, whether its ends sit inside the real 2nd-98th
percentiles, the arm-length slope (arm-length SDs per arm-angle SD; arm length is the landmark
path shoulder -> elbow -> wrist) beside the real meshes' own slope, height leakage beside its
real slope, and the per-vertex nearest-real ratio of the sweep meshes and of their ends.

    python benchmarks/arms.py --data data/arms3000 --system NAME=CKPT [--label L] [--append]
    python benchmarks/arms.py --table
"""

from __future__ import annotations

import json

from common import (
    RESULTS,
    add_data,
    add_rows,
    add_systems,
    append_row,
    make_parser,
    read_rows,
    table_head,
    table_row,
)
from diversity import row

FILE = RESULTS / "arms.jsonl"


def summary(result: dict) -> dict:
    """The raised-arms figures of one ``diversity.row`` result."""
    g, real = result["distribution"]["generated"], result["distribution"]["real"]
    c = result["control"]["raised_arms"]
    effect = c["effect_sd"]
    length = c["leakage_detail"]["arm_length"]
    height = c["leakage_detail"]["height"]
    return {
        "cov": g["cov"],
        "one_nna": g["one_nna"],
        "random_nearest_ratio": g["nearest_mm"] / real["nearest_mm"],
        "effect_sd": effect,
        "ends_inside": c["ends_inside"],
        "arm_length_slope": length["effect_sd"] / effect,
        "arm_length_real_slope": length["real_slope"],
        "height_leakage": height["leakage"],
        "height_real_slope": height["real_slope"],
        "sweep_nearest_ratio": c["nearest_ratio_sweep"],
        "ends_nearest_ratio": c["nearest_ratio_ends"],
        "sweeps": int(c.get("sweeps", 0)),
    }


def table(rows: list[dict]) -> str:
    head = ["row", "system", "step", "codes swept", "COV", "1-NNA", "random nearest ×",
            "angle effect SD",
            "ends inside", "arm-length slope (real)", "height leak (real)", "sweep nearest ×",
            "ends nearest ×"]  # fmt: skip
    out = table_head(head)
    for r in rows:
        s = r["summary"]
        out.append(table_row([
            r.get("label", ""), r["system"], str(r["step"]), str(s.get("sweeps") or 16),
            f"{s['cov']:.2f}",
            f"{s['one_nna']:.2f}", f"{s['random_nearest_ratio']:.2f}", f"{s['effect_sd']:+.2f}",
            str(s["ends_inside"]),
            f"{s['arm_length_slope']:+.2f} ({s['arm_length_real_slope']:+.2f})",
            f"{s['height_leakage']:.2f} ({s['height_real_slope']:.2f})",
            f"{s['sweep_nearest_ratio']:.2f}", f"{s['ends_nearest_ratio']:.2f}",
        ]))  # fmt: skip
    if rows:  # the ceiling: 300 other real meshes against the same held-out ones
        real = rows[0]["distribution"]["real"]
        slope = rows[0]["summary"]["arm_length_real_slope"]
        out.append(f"| real vs real | | | | {real['cov']:.2f} | {real['one_nna']:.2f} | 1.00 | | | "
                   f"{slope:+.2f} (real) | | | |")  # fmt: skip
    return "\n".join(out)


def main() -> None:
    parser = make_parser(__doc__)
    add_data(parser, help="anny-arms dataset directory")
    add_systems(parser)
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--sweeps", type=int, default=64,
                        help="codes swept (the arm-length slope varies by 0.1-0.2 between "
                        "sets of 16 codes)")  # fmt: skip
    add_rows(parser, FILE.name)
    args = parser.parse_args()
    if args.table:
        print(table(read_rows(FILE)))
        return
    from rank3dgan.data import load_dataset

    dataset = load_dataset(args.data)
    for name, path in args.system:
        result = row(name, path, dataset, args.samples, control=True, sweeps=args.sweeps)
        result = {"label": args.label, "data": args.data, "summary": summary(result), **result}
        print(json.dumps(result["summary"]), flush=True)
        if args.append:
            append_row(FILE, result)


if __name__ == "__main__":
    main()
