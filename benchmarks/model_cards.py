"""Model-card numbers of the shipped models, from their evaluation reports.

Reads ``models/reports/<name>/results.json`` (written by ``rank3dgan evaluate --out``) and
writes ``models/cards.json``: per model, its source and attributes and, per slider, the
measured effect, leakage and nearest-real ratio, which ``tests/apps/test_shipped.py`` checks
the shipped file against with independent measures. Prints one markdown table row per slider
(the README's table) and the JSON.

    python benchmarks/model_cards.py [--write]

``--write`` also puts the rows into the tables of README.md and models/README.md (the summary
table's rows, and each model section's metric table), leaving the prose as it is.

``pictures``: a card's identity pictures, for a model of several attributes (defaults: the
face model of age, gender and fat), into ``--out`` with their record ``identity_examples.json``:

- ``plane_age_gender.png``: ``generate`` of the age x gender plane (5 x 5, one z; ``--plane``);
- ``edit_age.png``: ``edit`` of a held-out face along age (its reconstruction and sweeps;
  ``--edit``);
- ``transfer_fat.png``: ``transfer`` of fat from the fattest held-out face to the leanest one
  (reference, target, output; ``--transfer``), with the measured positions printed as JSON.

    python benchmarks/model_cards.py pictures --checkpoint models/face-age-gender-cpu.pt \\
        --data data/face-agu --out models/reports/face-age-gender-cpu
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from common import make_parser

ROOT = Path(__file__).resolve().parents[1]
MODELS = {  # name -> (prepare source, source options)
    "body-weight-cpu.pt": ("anny-body-lite", None),
    "face-happy-cpu.pt": ("anny-face", {"spread": "range"}),
    "body-weight-gender-cpu.pt": ("anny-body-lite", None),
    "arms-raised-cpu.pt": ("anny-arms", {"lite": True}),
    "face-age-gender-cpu.pt": ("anny-face", {"spread": "range"}),
    "face-expressions-cpu.pt": ("anny-face", {"spread": "range"}),
}
LEAK_MEASURES = {"anny-face": ("height", "width", "depth")}
"""Leakage the cards bound, per source (default: height and overall size)."""
LEAK_TARGETS = {"anny-face": {"height": 0.2, "width": 0.2, "depth": 0.2}}
"""docs/targets.md's leakage targets per source (default: body height 0.1)."""
TARGETS = {"effect_sd": 1.0, "sweep_ratio": 1.5, "random_ratio": 1.5, "cov": 0.5, "one_nna": 0.65}
"""docs/targets.md's targets a card reports as met or not (``targets_met``); the shipped-model test
asserts each met one on a fresh re-measurement."""


EDIT_TARGETS = {"spearman_r": 0.95, "transfer_low": 0.9, "transfer_high": 1.1,
                "transfer_min": 0.75, "edit_to": 0.1}  # fmt: skip
"""The editing targets (r* Spearman, transfer carried, edit --to quantile error)."""


def card(name: str, source: str, options: dict | None, report: dict) -> tuple[dict, list[str]]:
    measures = LEAK_MEASURES.get(source, ("height", "size"))
    sliders, rows = {}, []
    for attribute in report["attributes"]:
        c = report["control"][attribute]
        leak = {m: c["leakage"][m]["leakage"] for m in measures if m in c["leakage"]}
        leak_targets = LEAK_TARGETS.get(source, {"height": 0.1})
        sliders[attribute] = {
            "targets_met": {
                "effect_sd": c["effect_sd"] >= TARGETS["effect_sd"],
                "ends_inside": bool(c["ends"]["inside"]),
                "sweep_ratio": c["sweep_nearest_real_ratio"] <= TARGETS["sweep_ratio"],
                # weight's height target only: other sliders move height in real data too
                **{
                    f"leakage {m}": leak[m] <= t
                    for m, t in leak_targets.items()
                    if m in leak and (source == "anny-face" or attribute == "weight")
                },
            },
            "leakage_targets": leak_targets,
            "measure": c["effect_measure"],
            "effect_sd": round(c["effect_sd"], 3),
            "leakage": {m: round(v, 3) for m, v in leak.items()},
            # What the test allows on a 300-mesh re-measurement: the card's value + 0.1.
            "leakage_at_most": {m: round(v + 0.1, 3) for m, v in leak.items()},
            "sweep_ratio": round(c["sweep_nearest_real_ratio"], 3),
            "sweep_ratio_at_most": round(c["sweep_nearest_real_ratio"] + 0.5, 3),
            "ends_inside": c["ends"]["inside"],
        }
        e = (report.get("editing") or {}).get(attribute)
        if e is not None:  # the editing figures and targets
            tr = e["transfer"]
            sliders[attribute]["editing"] = {
                "measure": e["measure"],
                "spearman_r": round(e["spearman_r"], 3),
                "transfer_mean": round(tr["mean"], 3),
                "transfer_min": round(tr["min"], 3),
                "edit_to_error": round(e["edit_to"]["mean_abs_error"], 3),
                "edit_to_max_error": round(e["edit_to"]["max_abs_error"], 3),
                "roundtrip_mm": round(e["roundtrip_mm"], 2),
                "targets_met": {
                    "spearman_r": e["spearman_r"] >= EDIT_TARGETS["spearman_r"],
                    "transfer_mean": EDIT_TARGETS["transfer_low"]
                    <= tr["mean"]
                    <= EDIT_TARGETS["transfer_high"],
                    "transfer_min": tr["min"] >= EDIT_TARGETS["transfer_min"],
                    "edit_to_error": e["edit_to"]["mean_abs_error"] <= EDIT_TARGETS["edit_to"],
                },
            }
        leak_text = ", ".join(f"{m} {v:.2f}" for m, v in leak.items())
        edit_text = "—"
        if e is not None:
            edit_text = f"{e['transfer']['mean']:.0%} ({e['spearman_r']:.2f})"
        rows.append(
            f"| {name.removesuffix('.pt')} | {attribute} | {c['effect_sd']:+.2f} SD of "
            f"{c['effect_measure']} | {leak_text} | {c['sweep_nearest_real_ratio']:.2f}× / "
            f"{report['nearest_real']['ratio']:.2f}× | {report['cov']:.2f} / "
            f"{report['one_nna']:.2f} | {report['ranking_accuracy'][attribute]['accuracy']:.3f} | "
            f"{report['reconstruction_mm']:.1f} mm | {report['mean_fid_matched']:.3f} "
            f"({report['mean_fid_real_floor']:.3f}) | {edit_text} |"
        )
    entry = {
        "source": source,
        "source_options": options,
        "attributes": report["attributes"],
        "step": report["step"],
        "sliders": sliders,
        "cov": round(report["cov"], 3),
        "one_nna": round(report["one_nna"], 3),
        "targets": TARGETS,
        "targets_met": {
            "cov": report["cov"] >= TARGETS["cov"],
            "one_nna": report["one_nna"] <= TARGETS["one_nna"],
            "random_ratio": report["nearest_real"]["ratio"] <= TARGETS["random_ratio"],
        },
        "nearest_real_ratio": round(report["nearest_real"]["ratio"], 3),
        "reconstruction_mm": round(report["reconstruction_mm"], 2),
        "mean_fid": round(report["mean_fid_matched"], 4),
        "calibration": report.get("calibration"),
    }
    return entry, rows


def _fid_row(report: dict) -> str:
    """The card's mean-FID row: matched (real floor), with their SDs where several draws."""
    n = report.get("fid_draws", 1)
    cells = []
    for key in ("mean_fid_matched", "mean_fid_real_floor"):
        sd = report.get(f"{key}_sd") if n > 1 else None
        cells.append(f"{report[key]:.4f}" + (f" ± {sd:.4f}" if sd is not None else ""))
    label = f"matched; real floor; mean ± SD of {n} draws" if n > 1 else "matched; real floor"
    return f"| mean-FID ({label}) | {cells[0]} ({cells[1]}) | | |"


def card_table(report: dict, source: str) -> str:
    """The model card's metric table (markdown) of one evaluation report."""
    yes = {True: "yes", False: "**no**", None: "—"}
    lines = ["| metric | value | target | met |", "|---|---|---|---|"]
    measures = LEAK_MEASURES.get(source, ("height", "size"))
    face = source == "anny-face"
    for a in report["attributes"]:
        c = report["control"][a]
        ends = c["ends"]
        lines.append(
            f"| {a}: effect on {c['effect_measure']} | **{c['effect_sd']:+.2f} SD** | "
            f"≥ {TARGETS['effect_sd']} | {yes[c['effect_sd'] >= TARGETS['effect_sd']]} |"
        )
        lines.append(
            f"| {a}: sweep ends inside the real 2nd–98th percentiles | medians "
            f"{ends['low_end_median']:.3g} and {ends['high_end_median']:.3g} in "
            f"[{ends['real_p2']:.3g}, {ends['real_p98']:.3g}]; "
            f"{ends['low_end_below_p2']:.0%} of r = −1 below, "
            f"{ends['high_end_above_p98']:.0%} of r = +1 above | inside | "
            f"{yes[bool(ends['inside'])]} |"
        )
        for m in measures:
            if m in c["leakage"]:
                lk = c["leakage"][m]
                limit = 0.2 if face else 0.1
                judged = face or (a == "weight" and m == "height")
                lines.append(
                    f"| {a}: {m} leakage (real slope) | {lk['leakage']:.2f} "
                    f"({lk['real_slope']:.2f}) | {'≤ ' + str(limit) if judged else ''} | "
                    f"{yes[lk['leakage'] <= limit] if judged else ''} |"
                )
        excess = {
            b: c["leakage"][f"ridge {b}"]["leakage_excess"]
            for b in report["attributes"]
            if b != a and f"ridge {b}" in c["leakage"]
        }
        if excess:  # a model of several sliders: how far each moves the others beyond the data
            worst = max(excess, key=excess.get)
            lines.append(
                f"| {a}: leakage into the other sliders beyond the real slopes, max | "
                f"{excess[worst]:.2f} ({worst}) | ≤ 0.2 | {yes[excess[worst] <= 0.2]} |"
            )
        lines.append(
            f"| {a}: nearest real, sweeps | {c['sweep_nearest_real_ratio']:.2f}× | "
            f"≤ 1.5× | {yes[c['sweep_nearest_real_ratio'] <= 1.5]} |"
        )
        e = (report.get("editing") or {}).get(a)
        if e is not None:
            tr, ed = e["transfer"], e["edit_to"]
            lines.append(
                f"| {a}: r* Spearman with the true value (held-out) | "
                f"{e['spearman_r']:.3f} | ≥ 0.95 | {yes[e['spearman_r'] >= 0.95]} |"
            )
            ok = 0.9 <= tr["mean"] <= 1.1 and tr["min"] >= 0.75
            lines.append(
                f"| {a}: transfer carries ({e['measure']}, {tr['pairs']} pairs) | "
                f"{tr['mean']:.0%} (min {tr['min']:.0%}, max {tr['max']:.0%}) | "
                f"90–110%, none < 75% | {yes[ok]} |"
            )
            lines.append(
                f"| {a}: edit --to R, quantile error mean / max | "
                f"{ed['mean_abs_error']:.3f} / {ed['max_abs_error']:.3f} | ≤ 0.1 | "
                f"{yes[ed['mean_abs_error'] <= 0.1]} |"
            )
    near = report["nearest_real"]["ratio"]
    lines.append(f"| nearest real, random samples | {near:.2f}× | ≤ 1.5× | {yes[near <= 1.5]} |")
    lines.append(
        f"| COV / 1-NNA ({report['distribution_meshes']} samples vs held-out) | "
        f"**{report['cov']:.2f} / {report['one_nna']:.2f}** | ≥ 0.5 / ≤ 0.65 | "
        f"{yes[report['cov'] >= 0.5 and report['one_nna'] <= 0.65]} |"
    )
    acc = report["ranking_accuracy"]["mean"]
    lines.append(
        f"| held-out ranking accuracy (critic) | {acc:.3f} | ≥ 0.97 | {yes[acc >= 0.97]} |"
    )
    lines.append(
        f"| round trip G(E(x)), held-out | {report['reconstruction_mm']:.1f} mm | "
        f"{'≤ 15 mm' if not face else ''} | "
        f"{yes[report['reconstruction_mm'] <= 15] if not face else ''} |"
    )
    lines.append(_fid_row(report))
    return "\n".join(lines)


def _splice_table(text: str, header: str, body: list[str], after: str = "") -> str:
    """``text`` with the rows of the first markdown table starting with ``header`` (after the
    line ``after``, when given) replaced by ``body``."""
    lines = text.split("\n")
    start = lines.index(after) if after else 0
    head = next(i for i in range(start, len(lines)) if lines[i].startswith(header))
    end = head + 2
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    return "\n".join(lines[: head + 2] + body + lines[end:])


def write_readmes(rows: list[str], tables: dict[str, str]) -> None:
    """Splice the summary rows and the per-model metric tables into the two READMEs."""
    summary = "| model | slider | effect |"
    for path in (ROOT / "README.md", ROOT / "models" / "README.md"):
        text = _splice_table(path.read_text(), summary, rows)
        if path.parent.name == "models":
            for name, table in tables.items():
                body = table.split("\n")[2:]
                text = _splice_table(text, "| metric | value |", body, after=f"## {name}")
        path.write_text(text)


def pictures(args: argparse.Namespace) -> dict:
    """The plane, edit and transfer pictures of a card, and their record."""
    import shutil
    import tempfile

    import numpy as np

    from rank3dgan.apps.edit import edit, transfer
    from rank3dgan.apps.generate import generate
    from rank3dgan.apps.meshio import write_mesh
    from rank3dgan.data import load_dataset
    from rank3dgan.render import render_grid, save_png

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ds = load_dataset(args.data)
    names = list(ds.attribute_names)
    held = np.flatnonzero(ds.mesh_split != 0)
    plane, swept, moved_attribute = tuple(args.plane), args.edit, args.transfer
    record = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        grid = generate(args.checkpoint, tmp / "plane", attributes=plane, steps=5, count=1,
                        size=128)  # fmt: skip
        shutil.copy(grid.grid, out / f"plane_{'_'.join(plane)}.png")
        face = held[0]
        mesh = write_mesh(ds.verts[face], ds.faces, tmp / "face.obj", "obj")
        edited = edit(args.checkpoint, mesh, tmp / "edit", attribute=swept, steps=4, size=128)
        shutil.copy(edited.grid, out / f"edit_{swept}.png")
        info = {k: v for k, v in edited.info.items() if k != "r_encoded_all"}
        true_value = float(ds.attributes[face, names.index(swept)])
        record[f"edit_{swept}"] = {"mesh": int(face), f"true_{swept}": true_value, **info}
        column = names.index(moved_attribute)
        values = ds.attributes[held, column]
        ref, tgt = held[np.argmax(values)], held[np.argmin(values)]
        ref_obj = write_mesh(ds.verts[ref], ds.faces, tmp / "ref.obj", "obj")
        tgt_obj = write_mesh(ds.verts[tgt], ds.faces, tmp / "tgt.obj", "obj")
        moved = transfer(args.checkpoint, ref_obj, tgt_obj, tmp / "moved.obj",
                         attribute=moved_attribute)  # fmt: skip
        image = render_grid(
            [ds.verts[ref], ds.verts[tgt], moved.verts[0]], ds.faces, cols=3, size=160,
            labels=[f"reference ({moved_attribute} {ds.attributes[ref, column]:.2f})",
                    f"target ({moved_attribute} {ds.attributes[tgt, column]:.2f})",
                    f"target with the reference's {moved_attribute}"],
        )  # fmt: skip
        save_png(image, out / f"transfer_{moved_attribute}.png")
        record[f"transfer_{moved_attribute}"] = {"reference": int(ref), "target": int(tgt),
                                                 **moved.info}  # fmt: skip
    (out / "identity_examples.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument(
        "--write", action="store_true",
        help="also put the rows into the tables of README.md and models/README.md",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="part", metavar="{pictures}")
    about = "a card's plane, edit and transfer pictures (generate, edit, transfer)"
    p = sub.add_parser("pictures", help=about, description=about)
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True, help="the model's dataset (held-out meshes)")
    p.add_argument("--out", required=True, help="the model's report folder")
    p.add_argument("--plane", nargs=2, default=["age", "gender"], metavar=("A", "B"))
    p.add_argument("--edit", default="age", help="the attribute a held-out mesh is swept along")
    p.add_argument("--transfer", default="fat", help="the attribute moved from one to another")
    args = parser.parse_args()
    if args.part == "pictures":
        print(json.dumps(pictures(args)))
        return

    cards, rows, tables = {}, [], {}
    for name, (source, options) in MODELS.items():
        path = ROOT / "models" / "reports" / name.removesuffix(".pt") / "results.json"
        if not path.is_file():
            continue
        entry, lines = card(name, source, options, json.loads(path.read_text()))
        cards[name] = entry
        rows += lines
    (ROOT / "models" / "cards.json").write_text(json.dumps(cards, indent=1) + "\n")
    print("| model | slider | effect | leakage | nearest real sweep / random | COV / 1-NNA | "
          "rank acc | G(E(x)) | mean-FID, 8 draws (floor) | transfer (r* ρ) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    for name, (source, _) in MODELS.items():
        path = ROOT / "models" / "reports" / name.removesuffix(".pt") / "results.json"
        if path.is_file():
            tables[name] = card_table(json.loads(path.read_text()), source)
            print(f"\n## {name}\n\n" + tables[name])
    if args.write:
        write_readmes(rows, tables)


if __name__ == "__main__":
    main()
