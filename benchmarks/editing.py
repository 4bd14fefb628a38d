"""The editing table (editing issue): one JSON row per checkpoint in results/editing.jsonl.

Per system and attribute, on held-out real meshes with known values (the ``evaluate`` editing
section, :mod:`rank3dgan.evaluation.editing_section`): the Spearman of the encoded r* against
the true attribute, the round trip, the fraction of the attribute that ``transfer`` carries
over heavy/light pairs (both ways) on an independent measure, and the quantile error of
``edit --to``.

    python benchmarks/editing.py --data data/lite3000 --system NAME=CKPT [--label L] [--append]
    python benchmarks/editing.py --table
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

FILE = Path(__file__).parent / "results" / "editing.jsonl"


def table(rows: list[dict]) -> str:
    head = ["row", "system", "data", "attribute", "measure", "r* Spearman", "round trip mm",
            "transfer mean (min, max)", "pairs", "edit --to error mean / max"]  # fmt: skip
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        for a, e in r["editing"].items():
            tr, ed = e["transfer"], e["edit_to"]
            out.append("| " + " | ".join([
                r.get("label", ""), r["system"], r["data"], a, e["measure"],
                f"{e['spearman_r']:.3f}", f"{e['roundtrip_mm']:.1f}",
                f"{tr['mean']:.0%} ({tr['min']:.0%}, {tr['max']:.0%})", str(tr["pairs"]),
                f"{ed['mean_abs_error']:.3f} / {ed['max_abs_error']:.3f}",
            ]) + " |")  # fmt: skip
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", help="dataset directory")
    parser.add_argument("--system", action="append", default=[], metavar="NAME=CKPT")
    parser.add_argument("--label", default="", help="stored with each row (e.g. the recipe)")
    parser.add_argument("--append", action="store_true", help="append to editing.jsonl")
    parser.add_argument("--table", action="store_true", help="print editing.jsonl as markdown")
    args = parser.parse_args()
    if args.table:
        rows = [json.loads(x) for x in FILE.read_text().splitlines() if x.strip()]
        print(table(rows))
        return
    from rank3dgan.baselines import load_system
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.editing_section import editing_report

    dataset = load_dataset(args.data)
    for item in args.system:
        name, _, path = item.partition("=")
        model = load_system(path)
        t = time.perf_counter()
        report = editing_report(model, dataset)
        row = {"label": args.label, "system": name, "checkpoint": path, "data": args.data,
               "step": int(getattr(model, "step", 0)), "editing": report,
               "seconds": time.perf_counter() - t}  # fmt: skip
        print(json.dumps(row), flush=True)
        if args.append:
            with open(FILE, "a") as f:
                f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
