"""Rank3DGAN next to the paper's comparison systems and the linear anchor, on one set of
mesh-level measures.

    python benchmarks/compare.py --dataset lite --system rank3dgan=models/body-weight-cpu.pt \\
        --system linear=runs/cmp/lite-linear/checkpoint-last.pt ...     # evaluate, keep rows
    python benchmarks/compare.py --table                                 # compare.md + PNGs

Each evaluated system appends one row to ``benchmarks/results/compare.jsonl`` (the latest row
per dataset and system wins): ``evaluate_system``'s effect and leakage on the output meshes,
the Chamfer nearest-real ratio on 10k surface points, the training time (baselines: their
record; Rank3DGAN: the model card's), generation time per mesh and the file size. ``--table``
writes ``compare.md`` and one interpolation figure per dataset (``compare.png`` for the body
weight): a row per system, r = -1 ... 1, each system's own z drawn with seed 0 (a z is not
shared across systems). A voxel baseline's row also has its one-piece fraction: the share of
its random samples, and of as many held-out meshes voxelised on its grid, whose largest
face-connected part holds >= 90% of the occupied cells.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from common import (
    RESULTS,
    add_systems,
    append_row,
    cell,
    load_fcn,
    load_system,
    make_parser,
    read_rows,
    table_head,
    table_row,
)

ROWS = RESULTS / "compare.jsonl"
DATASETS = {
    "lite": {"data": "data/lite3000", "attribute": "weight", "title": "anny-body-lite, weight"},
    "arms": {
        "data": "data/arms3000",
        "attribute": "raised_arms",
        "title": "anny-arms, raised arms",
    },
    "face": {"data": "data/face-happy-range", "attribute": "happy", "title": "anny-face, happy"},
}
FIGURE = {"lite": "compare.png", "arms": "compare-arms.png", "face": "compare-face.png"}
R_VALUES = (-1.0, -0.5, 0.0, 0.5, 1.0)
FIGURE_SEED = 0
"""Each system's figure row uses its own z drawn with this seed (a typical sample: z = 0, the
mode, is atypical for a generator trained on N(0, I) draws and leaves the voxel GAN empty)."""
CARD_MINUTES = {  # models/README.md, "time" rows (one shared CPU thread)
    "body-weight-cpu.pt": 7.1,
    "face-happy-cpu.pt": 14.1,
    "arms-raised-cpu.pt": 26.1,
}


def system_record(path: str):  # noqa: ANN201
    """(model, kind, training minutes or None) of a Rank3DGAN or baseline checkpoint."""
    from rank3dgan.baselines import BaselineModel

    model = load_system(path)  # one read of the file, either format
    if isinstance(model, BaselineModel):
        seconds = model.record.get("train_seconds", model.record.get("fit_seconds"))
        return model, model.kind, None if seconds is None else seconds / 60
    return model, "rank3dgan", CARD_MINUTES.get(Path(path).name)


def card_mean_fid(path: str) -> float | None:
    """The mean-FID of a shipped model's card (models/cards.json), None for other files."""
    cards = Path(__file__).parents[1] / "models" / "cards.json"
    card = json.loads(cards.read_text()).get(Path(path).name, {}) if cards.exists() else {}
    return card.get("mean_fid")


def evaluate_row(dataset_key: str, name: str, path: str, quick: bool, fcn: str | None) -> dict:
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.sample_distribution import distribution_report
    from rank3dgan.evaluation.systems import SystemEvalConfig, evaluate_system

    spec = DATASETS[dataset_key]
    model, kind, minutes = system_record(path)
    config = (
        SystemEvalConfig(sweeps=4, samples=4, reference=40, holdout=4)
        if quick
        else SystemEvalConfig()
    )
    start = time.perf_counter()
    dataset = load_dataset(spec["data"])
    report = evaluate_system(model, dataset, config, log=print)
    entry = report["control"].get(spec["attribute"], {})
    # COV / MMD / 1-NNA and, through the template's W, mean-FID of one set of random samples
    # (per-vertex for template-topology systems, Chamfer otherwise), with the real ceiling.
    net = load_fcn(fcn)
    distribution = distribution_report(model, dataset, samples=40 if quick else 300, fcn=net)
    pieces = voxel_pieces(model, dataset, 40 if quick else 300) if kind == "voxel" else None
    return {
        "dataset": dataset_key,
        "system": name,
        "kind": kind,
        "checkpoint": path,
        "attribute": spec["attribute"],
        "effect_measure": entry.get("effect_measure"),
        "effect_sd": entry.get("effect_sd"),
        "ends": entry.get("ends"),
        "leakage": {k: v["leakage"] for k, v in entry.get("leakage", {}).items()},
        "leakage_detail": entry.get("leakage", {}),
        "nearest_real": report["nearest_real"],
        "train_minutes": minutes,
        "generation_ms_per_mesh": 1000 * report["generation_seconds_per_mesh"],
        "size_mb": Path(path).stat().st_size / 2**20,
        "mean_fid": (distribution["mean_fid"] or {}).get("generated"),
        "mean_fid_card": card_mean_fid(path) if kind == "rank3dgan" else None,
        "distribution": distribution,
        "pieces": pieces,
        "evaluation_seconds": time.perf_counter() - start,
        "config": report["config"],
        "note": entry.get("note"),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "quick": quick,
    }


def latest_rows() -> list[dict]:
    """The latest row of each (dataset, system) in compare.jsonl, in the order they first came."""
    rows = {(row["dataset"], row["system"]): row for row in read_rows(ROWS)}
    return list(rows.values())


LEAKS = {"lite": ("height", "width", "depth"), "arms": ("height", "arm_length", "volume"),
         "face": ("height", "width", "depth")}  # fmt: skip


def real_slopes(key: str, count: int = 200) -> dict[str, float]:
    """How far each measure moves per SD of the attribute's measure over real training meshes,
    taken along the ground-truth attribute (``slider_effect``'s ``real_slope``): the leakage a
    perfect slider would show."""
    import numpy as np

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.measures import MEASURE_OF, slider_effect
    from rank3dgan.evaluation.shapes import calibrate_neck_ratio, shape_measures

    spec = DATASETS[key]
    if not Path(spec["data"]).is_dir():
        print(
            f"real slopes of {key}: no {spec['data']} here (prepare it as compare_commands.md says)"
        )
        return {}
    ds = load_dataset(spec["data"])
    target = MEASURE_OF.get(spec["attribute"])
    if target is None:
        return {}
    train = np.flatnonzero(ds.mesh_split == 0)[:count]
    verts = np.asarray(ds.verts[train], dtype=np.float64)
    arms = key == "arms"
    lm = dict(zip(ds.structure.landmark_names, ds.structure.landmarks, strict=True))
    ratio = calibrate_neck_ratio(verts[:24], ds.faces, lm["neck_back"]) if arms else 0.83
    m = shape_measures([(v, ds.faces) for v in verts], arms=arms, neck_ratio=ratio)
    others = {k: v for k, v in m.items() if k != target}
    dummy = np.zeros((1, 2))
    effect = slider_effect(
        np.array([[0.0, 1.0]]), {k: dummy for k in others}, m[target], others,
        ds.attributes[train, ds.attribute_names.index(spec["attribute"])],
    )  # fmt: skip
    return {k: v["real_slope"] for k, v in effect["leakage"].items()}


def voxel_pieces(model, dataset, count: int) -> dict:
    """One-piece fractions (largest face-connected part >= 90% of the occupied cells) of a
    voxel baseline's random samples (seed 0, r uniform) and of as many held-out real meshes
    voxelised on its grid."""
    import numpy as np
    import torch

    from rank3dgan.baselines.voxel import voxelize_all
    from rank3dgan.evaluation.pieces import largest_part_share, one_piece_fraction

    z = model.sample_latents(count, seed=0)
    r = torch.rand(count, model.num_attributes, generator=torch.Generator().manual_seed(0))
    generated = largest_part_share(model.occupancy(z, r * 2 - 1).cpu().numpy())
    held = np.asarray(dataset.verts[np.flatnonzero(dataset.mesh_split == 1)[:count]], np.float64)
    lo, hi = model.box_lo, model.box_hi
    real = largest_part_share(voxelize_all(held, dataset.faces, lo, hi, model.resolution))
    return {"generated": one_piece_fraction(generated), "real": one_piece_fraction(real),
            "count": count}  # fmt: skip


def table(rows: list[dict], slopes: dict[str, dict[str, float]] | None = None) -> str:
    out = []
    for key, spec in DATASETS.items():
        mine = [r for r in rows if r["dataset"] == key]
        if not mine:
            continue
        leaks = LEAKS[key]
        out += [f"### {spec['title']}", ""]
        head = ["system", "effect (SD)", "measure", *[f"leak {x}" for x in leaks]]
        head += ["nearest real × (Chamfer mm)", "distance", "COV", "MMD mm", "1-NNA"]
        head += ["nearest held-out × (mm)", "mean-FID", "one piece", "train min", "ms / mesh"]
        head += ["MB"]
        out += table_head(head)
        ceilings: dict[str, dict] = {}
        for r in mine:
            near = r["nearest_real"]
            cells = [r["system"], cell(r["effect_sd"], "+.2f"), r["effect_measure"] or "–"]
            cells += [cell(r["leakage"].get(x)) for x in leaks]
            cells += [
                f"{cell(near['ratio'])} ({near['generated_mm']:.1f} / {near['holdout_mm']:.1f})"
            ]
            cells += distribution_cells(r.get("distribution"), "generated")
            pieces = r.get("pieces") or {}
            cells += [cell(r.get("mean_fid"), ".3f"), cell(pieces.get("generated"), ".2f")]
            cells += [cell(r["train_minutes"], ".1f")]
            cells += [cell(r["generation_ms_per_mesh"], ".1f"), cell(r["size_mb"], ".1f")]
            out.append(table_row(cells))
            if r.get("distribution"):
                ceilings.setdefault(r["distribution"]["distance"], r)
        for distance, r in sorted(ceilings.items()):
            d = r["distribution"]
            cells = [f"real vs real ({distance})", "", "", *[""] * len(leaks), ""]
            cells += distribution_cells(d, "real")
            real_pieces = next((x["pieces"]["real"] for x in mine if x.get("pieces")), None)
            pieces = cell(real_pieces, ".2f") if distance != "per-vertex" else ""
            cells += [cell((d.get("mean_fid") or {}).get("real"), ".3f"), pieces, "", "", ""]
            out.append(table_row(cells))
        slope = (slopes or {}).get(key)
        if slope:
            cells = [
                "real meshes (slope)",
                "",
                "",
                *[cell(abs(slope.get(x, float("nan")))) for x in leaks],
            ]
            out.append(table_row(cells + [""] * 12))
        dated = ", ".join(f"{r['system']} {r.get('date', '?')} (`{r['checkpoint']}`)" for r in mine)
        out += ["", f"Evaluated: {dated}.", ""]
    return "\n".join(out)


def distribution_cells(d: dict | None, which: str) -> list[str]:
    """distance, COV, MMD, 1-NNA and the nearest held-out ratio of one distribution row."""
    if not d:
        return ["–"] * 5
    g, real = d[which], d["real"]
    ratio = g["nearest_mm"] / max(real["nearest_mm"], 1e-12)
    return [
        d["distance"],
        cell(g["cov"]),
        cell(g["mmd_mm"], ".1f"),
        cell(g["one_nna"]),
        f"{cell(ratio)} ({g['nearest_mm']:.1f})",
    ]


def figure(key: str, rows: list[dict]) -> Path | None:
    """One row per system: G(0, r) for r in R_VALUES, one camera and scale for all."""
    import torch

    from rank3dgan.evaluation.systems import as_system
    from rank3dgan.render import render_grid, save_png

    mine = [r for r in rows if r["dataset"] == key and Path(r["checkpoint"]).is_file()]
    missing = [r["system"] for r in rows if r["dataset"] == key and r not in mine]
    if missing:
        print(f"{FIGURE[key]}: no checkpoint here for {', '.join(missing)}; drawn without them")
    if not mine:
        return None
    meshes, labels = [], []
    for r in mine:
        model = load_system(r["checkpoint"])
        system = as_system(model)
        z = system.sample_latents(1, seed=FIGURE_SEED).expand(len(R_VALUES), -1)
        rr = torch.tensor(R_VALUES)[:, None]
        for (v, f), value in zip(system.mesh_list(z, rr), R_VALUES, strict=True):
            meshes.append((v, f))
            labels.append(f"{r['system']} r={value:+.1f}")
    image = render_grid(
        [v for v, _ in meshes], [f for _, f in meshes], rows=len(mine), cols=len(R_VALUES),
        labels=labels, views=("front",), size=160,
    )  # fmt: skip
    return save_png(image, RESULTS / FIGURE[key])


NOTES = """\
How to read it: effect = change of the attribute's measure from r = -1 to +1 over 16 codes z
(the other attributes at 0), in SDs of 200 real training meshes measured the same way; leak =
how far another measure moves, in its own SDs, per unit of that effect; nearest real × = mean
Chamfer distance (10k surface points against a 100k-point sample, both directions) from 32
random G(z, r) to the nearest of 200 training meshes, over the same for 32 held-out real
meshes (in brackets: generated / held-out mm). Volume is exact on closed meshes (template and
marching-cubes meshes) and taken from the sealed occupancy of the surface samples on AtlasNet's
open patches. The arm angle and arm length need no correspondence: the hand tips are the
points geodesically farthest from the soles inside the body's 2 cm occupancy grid, the neck is
on the midline at a height fitted on real meshes (agreement with the landmark measure on 120
real anny-arms bodies: correlation 0.999, RMS 2.4°; arm length is neck to hand tip, not the
landmark shoulder to wrist). The "real meshes (slope)" row is how far each measure moves per SD
of the attribute's measure when the real attribute changes: the leakage a slider that follows
the data exactly would show (heavier bodies are deeper, too). The distribution columns come
from one set of 300 random samples (z by each system's recipe, r ~ U(-1, 1) on the user's
scale) against 300 held-out meshes: COV, MMD and 1-NNA (ideal 0.5) by the exact per-vertex
distance for systems in the template's correspondence (Rank3DGAN, linear, gmm), and by a
symmetric Chamfer distance on 1,024 surface points for the others (voxel, AtlasNet), as the
distance column says; "nearest held-out ×" is the samples' mean distance to their nearest
held-out mesh over the same for 300 other real meshes. The "real vs real" rows are those 300
other real (training) meshes against the same held-out ones, the ceiling, once per distance.
mean-FID is of the same samples' charts through the template's W (chart FCN features;
template-topology systems only; its real-vs-real row is the floor). Train minutes: one CPU
thread on the shared 2-core machine (Rank3DGAN: its model card). The figure rows use each
system's own z drawn with seed 0: a typical sample, not the same z (the systems' codes differ).
Voxel on anny-arms has no effect: its bodies are fragments in which no hands can be found.
Each row is the latest evaluation of its system on its dataset in compare.jsonl, dated under
its table with the file it read; `make compare` remakes them all. Real anny bodies voxelised
on the voxel baseline's 32³ grid are one piece in every case (the "one piece" column's
real-vs-real row), so a voxel sample's fragments are the GAN's, not the grid's.
"""


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--dataset", choices=sorted(DATASETS))
    add_systems(parser)
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    parser.add_argument("--fcn", help="chart FCN of the dataset (`rank3dgan train-fcn`), for "
                        "mean-FID of template-topology systems")  # fmt: skip
    parser.add_argument("--table", action="store_true", help="write compare.md and the figures")
    parser.add_argument("--figures", default=",".join(DATASETS),
                        help="datasets whose figure --table redraws (default: all)")  # fmt: skip
    args = parser.parse_args()
    if args.system and not args.dataset:
        parser.error("--system needs --dataset")
    if args.system or args.table:
        import torch

        torch.set_num_threads(1)
    for name, path in args.system:
        row = evaluate_row(args.dataset, name, path, args.quick, args.fcn)
        append_row(ROWS, row)
        print(json.dumps(row))
    if args.table:
        rows = latest_rows()
        slopes = {k: real_slopes(k) for k in DATASETS if any(r["dataset"] == k for r in rows)}
        text = "# Rank3DGAN and the comparison systems\n\n" + NOTES + "\n" + table(rows, slopes)
        commands = RESULTS / "compare_commands.md"
        if commands.exists():
            text += "\n" + commands.read_text()
        for key in DATASETS:
            redraw = key in args.figures.split(",")
            path = figure(key, rows) if redraw else RESULTS / FIGURE[key]
            path = path if path is not None and path.exists() else None
            if path is not None:
                text += f"\n![{DATASETS[key]['title']}]({path.name})\n"
        (RESULTS / "compare.md").write_text(text)
        print(f"wrote {RESULTS / 'compare.md'}")


if __name__ == "__main__":
    main()
