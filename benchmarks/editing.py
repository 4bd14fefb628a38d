"""The editing table: one JSON row per checkpoint in results/editing.jsonl.

Per system and attribute, on held-out real meshes with known values (the ``evaluate`` editing
section, :mod:`rank3dgan.evaluation.editing_section`): the Spearman of the encoded r* against
the true attribute, the round trip, the fraction of the attribute that ``transfer`` carries
over heavy/light pairs (both ways) on an independent measure, and the quantile error of
``edit --to``.

    python benchmarks/editing.py --data data/lite3000 --system NAME=CKPT [--label L] [--append]
    python benchmarks/editing.py --table
"""

from __future__ import annotations

import json
import time

from common import (
    RESULTS,
    add_data,
    add_rows,
    add_systems,
    append_row,
    load_system,
    make_parser,
    read_rows,
    table_head,
    table_row,
)

FILE = RESULTS / "editing.jsonl"


def table(rows: list[dict]) -> str:
    head = ["row", "system", "data", "attribute", "measure", "r* Spearman", "round trip mm",
            "transfer mean (min, max)", "pairs", "edit --to error mean / max"]  # fmt: skip
    out = table_head(head)
    for r in rows:
        for a, e in r["editing"].items():
            tr, ed = e["transfer"], e["edit_to"]
            out.append(table_row([
                r.get("label", ""), r["system"], r["data"], a, e["measure"],
                f"{e['spearman_r']:.3f}", f"{e['roundtrip_mm']:.1f}",
                f"{tr['mean']:.0%} ({tr['min']:.0%}, {tr['max']:.0%})", str(tr["pairs"]),
                f"{ed['mean_abs_error']:.3f} / {ed['max_abs_error']:.3f}",
            ]))  # fmt: skip
    return "\n".join(out)


def main() -> None:
    parser = make_parser(__doc__)
    add_data(parser)
    add_systems(parser)
    add_rows(parser, FILE.name)
    args = parser.parse_args()
    if args.table:
        print(table(read_rows(FILE)))
        return
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.editing_section import editing_report

    dataset = load_dataset(args.data)
    for name, path in args.system:
        model = load_system(path)
        t = time.perf_counter()
        report = editing_report(model, dataset)
        row = {"label": args.label, "system": name, "checkpoint": path, "data": args.data,
               "step": int(getattr(model, "step", 0)), "editing": report,
               "seconds": time.perf_counter() - t}  # fmt: skip
        print(json.dumps(row), flush=True)
        if args.append:
            append_row(FILE, row)


if __name__ == "__main__":
    main()
