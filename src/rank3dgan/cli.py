"""Command-line interface: parses arguments and calls one library function per subcommand.

Errors the user can fix (bad mesh, bad landmarks, missing files) print one ``error:`` line and
exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from rank3dgan import __version__

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, KeyError)


def _structure(args: argparse.Namespace):  # noqa: ANN202
    from rank3dgan.charts.structure import ChartStructure, StructureError, parse_charts

    if not args.landmarks or not args.triplets:
        raise StructureError(
            "give the chart structure: --landmarks VERTEX_ID ... and --triplets a,b,c ..."
            " (a,b,c index the landmark list; a quadruplet a,b,c,d makes a disk chart)"
        )
    return ChartStructure(tuple(args.landmarks), parse_charts(args.triplets))


def _add_structure_options(parser: argparse.ArgumentParser, optional_mesh: bool = False) -> None:
    if optional_mesh:
        parser.add_argument("mesh", nargs="?", help="mesh file (OBJ, PLY or OFF)")
    else:
        parser.add_argument("mesh", help="mesh file (OBJ, PLY or OFF)")
    parser.add_argument(
        "--landmarks", type=int, nargs="+", metavar="ID", help="landmark vertex ids (0-based)"
    )
    parser.add_argument(
        "--triplets",
        nargs="+",
        metavar="a,b,c",
        help="charts as indices into --landmarks: 'a,b,c' sphere chart (c is the pi-cone, the"
        " middle of the cut) or one 'a,b,c,d' disk chart (boundary landmarks in boundary order)",
    )
    parser.add_argument(
        "--size",
        type=int,
        default=None if optional_mesh else 64,
        help="chart grid size n (even; default 64, or the dataset's size with --data)",
    )
    parser.add_argument(
        "--solver",
        choices=("auto", "scipy", "cholmod"),
        default="auto",
        help="sparse solver for flattening (auto: CHOLMOD when installed, else scipy)",
    )


def _cmd_charts(args: argparse.Namespace) -> int:
    from rank3dgan.charts.api import write_charts

    summary = write_charts(args.mesh, _structure(args), args.size, args.out, args.png, args.solver)
    print(json.dumps(summary) if args.json else f"wrote {summary['out']} {summary['shape']}")
    return 0


def _cmd_roundtrip(args: argparse.Namespace) -> int:
    from rank3dgan.data.roundtrip import roundtrip_dataset, roundtrip_file

    if (args.mesh is None) == (args.data is None):
        raise ValueError("give either a MESH file or --data DIR (a dataset directory)")
    if args.data is not None:
        report = roundtrip_dataset(
            args.data, args.size, args.count, args.flatten, args.units, args.solver, args.seed
        )
        print(json.dumps(report) if args.json else _roundtrip_line(report))
        return 0
    size = 64 if args.size is None else args.size
    structure = _structure(args) if args.landmarks or args.triplets else None
    report = roundtrip_file(args.mesh, structure, size, args.units, args.solver)
    if args.json:
        print(json.dumps(report))
    else:
        print(
            f"{report['mesh']}: mean {report['mean_mm']:.3f} mm, median {report['median_mm']:.3f},"
            f" p99 {report['p99_mm']:.3f}, max {report['max_mm']:.3f};"
            f" flips {report['flipped_triangles']} (all {report['flipped_triangles_all']});"
            f" coverage {'ok' if report['coverage_ok'] else 'NOT ok'};"
            f" rigidity {report['rigidity_rank']}/{report['rigidity_full_rank']};"
            f" {report['seconds']:.2f} s"
        )
    return 0


def _roundtrip_line(report: dict) -> str:
    return (
        f"{report['data']} ({report['meshes']} meshes, {report['flatten']} flattening,"
        f" {report['size']}^2): mean {report['mean_mm']:.3f} mm, median"
        f" {report['median_mm']:.3f}, p99 {report['p99_mm']:.3f}, max {report['max_mm']:.3f};"
        f" flips {report['flipped_triangles']}; {report['seconds']:.1f} s"
    )


def _parse_options(items: Sequence[str]) -> dict:
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--option {item!r} must look like KEY=VALUE")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return options


def _cmd_prepare(args: argparse.Namespace) -> int:
    from rank3dgan.data import prepare_dataset, summary

    options = _parse_options(args.option)
    for key, value in (
        ("path", args.path),
        ("structure", args.structure),
        ("n_components", args.components),
        ("scale", args.scale),
    ):
        if value is not None:
            options[key] = value
    if args.lite:
        options["lite"] = True

    def progress(done: int, total: int) -> None:
        if not args.quiet:
            print(f"\rprepare: {done}/{total} meshes", end="", file=sys.stderr, flush=True)

    ds = prepare_dataset(
        args.source,
        args.out,
        n_meshes=args.meshes,
        n_pairs=args.pairs,
        attributes=args.attributes,
        holdout=args.holdout,
        label_noise=args.label_noise,
        seed=args.seed,
        chart_size=args.chart_size,
        source_options=options,
        overwrite=args.overwrite,
        batch=args.batch,
        progress=progress,
    )
    if not args.quiet:
        print(file=sys.stderr)
    print(summary(ds))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from rank3dgan.training import parse_overrides, train

    overrides = parse_overrides(args.set or [])
    if args.encoder_steps is not None:
        overrides["encoder_steps"] = args.encoder_steps
    path = train(
        args.preset,
        args.data,
        args.out,
        steps=args.steps,
        device=args.device,
        resume=args.resume,
        overrides=overrides,
        dry_run=args.dry_run,
    )
    if not args.dry_run:
        print(f"wrote {path}")
    return 0


def _add_train_parser(sub: argparse._SubParsersAction) -> None:
    from rank3dgan.training.config import TRAIN_PRESETS, describe_fields

    train = sub.add_parser(
        "train",
        help="train a Rank3DGAN model on a prepared dataset",
        description="Train G, D and E on a dataset directory (`rank3dgan prepare`). The run"
        " directory gets config.json, log.jsonl, tensorboard/, samples/ and checkpoint-last.pt."
        " Several processes: torchrun --nproc-per-node N -m rank3dgan train ...",
        epilog="config fields for --set KEY=VALUE:\n" + describe_fields(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    train.add_argument(
        "--preset", required=True, metavar="NAME", help=f"one of {', '.join(TRAIN_PRESETS)}"
    )
    train.add_argument("--data", help="dataset directory (required unless --dry-run)")
    train.add_argument("--out", default="run", help="run directory (default ./run)")
    train.add_argument("--steps", type=int, help="GAN steps (default: the preset's)")
    train.add_argument(
        "--encoder-steps",
        type=int,
        help="encoder steps after the GAN (default: the preset's; 0 skips the encoder)",
    )
    train.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    train.add_argument(
        "--resume", action="store_true", help="continue OUT/checkpoint-last.pt exactly"
    )
    train.add_argument("--dry-run", action="store_true", help="print the resolved config")
    train.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a config field (repeat)"
    )
    train.set_defaults(func=_cmd_train)


def _wrote(result) -> str:  # noqa: ANN001
    extras = "".join(f", {p.name}" for p in (result.grid, result.latents) if p is not None)
    count = len(result.files)
    return f"wrote {count} mesh{'es' if count != 1 else ''}{extras} to {result.out}"


def _cmd_generate(args: argparse.Namespace) -> int:
    from rank3dgan.apps.generate import generate, regenerate_to

    if args.latents is not None:
        result = regenerate_to(
            args.latents,
            args.out,
            args.checkpoint,
            args.format,
            args.overwrite,
            args.size,
            args.device,
        )
    else:
        if args.checkpoint is None:
            raise ValueError("give --checkpoint CKPT (or --latents latents.json to regenerate)")
        result = generate(
            args.checkpoint,
            args.out,
            attributes=args.attribute,
            steps=args.steps,
            seed=args.seed,
            count=args.count,
            fixed=args.r or [],
            random_r=args.random_r,
            fmt=args.format or "obj",
            overwrite=args.overwrite,
            size=args.size,
            device=args.device,
        )
    print(_wrote(result))
    return 0


def _cmd_edit(args: argparse.Namespace) -> int:
    from rank3dgan.apps.edit import edit

    result = edit(
        args.checkpoint,
        args.mesh,
        args.out,
        attribute=args.attribute,
        steps=args.steps,
        to=args.to,
        fmt=args.format,
        units=args.units,
        overwrite=args.overwrite,
        size=args.size,
        device=args.device,
    )
    info = result.info
    print(f"encoded {info['attribute']} r* = {info['r_encoded']:+.3f}; {_wrote(result)}")
    return 0


def _cmd_transfer(args: argparse.Namespace) -> int:
    from rank3dgan.apps.edit import transfer

    result = transfer(
        args.checkpoint,
        args.reference,
        args.target,
        args.out,
        attribute=args.attribute,
        fmt=args.format,
        units=args.units,
        device=args.device,
    )
    info = result.info
    print(
        f"{info['attribute']}: reference r = {info['r_reference']:+.3f}, target r ="
        f" {info['r_target']:+.3f}; applied {info['r_applied']:+.3f}; wrote {result.out}"
    )
    return 0


def _add_apps_parsers(sub: argparse._SubParsersAction) -> None:
    from rank3dgan.apps.meshio import MESH_FORMATS, UNITS

    def common(parser: argparse.ArgumentParser, checkpoint_required: bool = True) -> None:
        parser.add_argument(
            "--checkpoint",
            required=checkpoint_required,
            metavar="CKPT",
            help="trained checkpoint (RUN/checkpoint-last.pt or models/*.pt)",
        )
        parser.add_argument(
            "--format", choices=MESH_FORMATS, help="mesh format (default obj, or the --out suffix)"
        )
        parser.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")

    def inputs(parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--units",
            choices=tuple(UNITS),
            default="m",
            help="length unit of the input meshes (default m; they must be in the template's"
            " vertex order and frame, as generated and dataset meshes are)",
        )

    gen = sub.add_parser(
        "generate",
        help="meshes of G(z, r): r swept over [-1, 1] for fixed z, or random samples",
        description="Generate meshes for fixed z (--seed, --count) with r swept over [-1, 1]"
        " (--attribute A: a line of --steps meshes; --attribute A B: a steps x steps plane)."
        " OUT gets the meshes (file names carry r), grid.png and latents.json; --latents"
        " latents.json regenerates those meshes exactly.",
    )
    common(gen, checkpoint_required=False)
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument(
        "--attribute",
        nargs="+",
        metavar="NAME",
        help="one or two attributes to sweep (default: the model's only attribute, unless"
        " --r or --random-r sets it)",
    )
    gen.add_argument("--steps", type=int, default=7, help="values per swept attribute (7)")
    gen.add_argument("--seed", type=int, default=0, help="seed of z (0)")
    gen.add_argument("--count", type=int, default=1, help="number of codes z (1)")
    gen.add_argument(
        "--r",
        action="append",
        metavar="NAME=VALUE",
        help="hold an attribute at a value in [-1, 1] (repeat; others are 0)",
    )
    gen.add_argument(
        "--random-r",
        action="store_true",
        help="draw attributes neither swept nor fixed from U(-1, 1) (seeded)",
    )
    gen.add_argument("--latents", metavar="JSON", help="regenerate the meshes of a latents.json")
    gen.add_argument("--size", type=int, default=192, help="pixels per view in grid.png (192)")
    gen.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    gen.set_defaults(func=_cmd_generate)

    ed = sub.add_parser(
        "edit",
        help="encode a mesh and regenerate it with one attribute changed",
        description="Encode MESH to (z*, r*) and write its reconstruction and two sweeps, r in"
        " [-1, r*] and [r*, 1], with grid.png and latents.json; --to VALUE writes one edited"
        " mesh (to --out itself when it ends in .obj/.ply/.glb).",
    )
    common(ed)
    inputs(ed)
    ed.add_argument("--mesh", required=True, help="input mesh (template correspondence)")
    ed.add_argument("--attribute", metavar="NAME", help="attribute to edit (default: the only)")
    ed.add_argument("--out", required=True, help="output folder (or mesh file with --to)")
    ed.add_argument("--steps", type=int, default=5, help="meshes per sweep (5)")
    ed.add_argument("--to", type=float, metavar="R", help="write one mesh with r = R in [-1, 1]")
    ed.add_argument("--size", type=int, default=192, help="pixels per view in grid.png (192)")
    ed.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    ed.set_defaults(func=_cmd_edit)

    tr = sub.add_parser(
        "transfer",
        help="apply a reference mesh's attribute value to a target mesh",
        description="Encode both meshes; write G(z_target, r) where r is the target's r with"
        " ATTRIBUTE replaced by the reference's (clipped to [-1, 1]).",
    )
    common(tr)
    inputs(tr)
    tr.add_argument("--reference", required=True, help="mesh whose attribute value is taken")
    tr.add_argument("--target", required=True, help="mesh that receives it")
    tr.add_argument("--attribute", metavar="NAME", help="attribute (default: the only one)")
    tr.add_argument("--out", required=True, help="output mesh file (.obj, .ply or .glb)")
    tr.set_defaults(func=_cmd_transfer)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rank3dgan.evaluation import evaluate

    report = evaluate(
        args.checkpoint,
        args.data,
        fcn=args.fcn,
        out_dir=args.out,
        n_samples=args.samples,
        device=args.device,
        calibrated=not args.no_calibration,
    )
    if args.json:
        print(json.dumps(report))
    else:
        rank = (report.get("ranking_accuracy") or {}).get("mean")
        for name, entry in (report.get("control") or {}).items():
            if isinstance(entry, dict) and entry.get("effect_measure"):
                print(
                    f"{name}: effect {entry['effect_sd']:+.2f} SD of {entry['effect_measure']}"
                    f" (trusted: {entry['effect_trusted']}); leakage max"
                    f" {entry['max_leakage']:.2f}, height"
                    f" {entry['leakage'].get('height', {}).get('leakage', float('nan')):.2f};"
                    f" sweep nearest-real ratio {entry['sweep_nearest_real_ratio']:.2f}"
                )
        print(
            f"mean-FID {report['mean_fid_matched']:.3f} (real floor"
            f" {report['mean_fid_real_floor']:.3f}); ranking accuracy {rank};"
            f" MMD {report['mmd_mm']:.1f} mm, COV {report['cov']:.2f}, 1-NNA"
            f" {report['one_nna']:.2f}; nearest real {report['nearest_real']['generated_mm']:.1f}"
            f" mm (ratio {report['nearest_real']['ratio']:.2f})"
            + (f"; report {report['report']}" if report.get("report") else "")
        )
    return 0


def _cmd_train_fcn(args: argparse.Namespace) -> int:
    from rank3dgan.evaluation import train_fcn

    _, summary = train_fcn(args.data, args.out, steps=args.steps, device=args.device, log=True)
    print(
        json.dumps(summary)
        if args.json
        else f"wrote {summary['out']}: held-out pixel accuracy {summary['pixel_accuracy']:.3f},"
        f" mean IoU {summary['mean_iou']:.3f} ({summary['seconds']:.0f} s)"
    )
    return 0


def _add_evaluation_parsers(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser(
        "evaluate",
        help="mean-FID, KID, ranking accuracy, attribute control, MMD/COV/1-NNA of a checkpoint",
        description="Evaluate a checkpoint on its dataset's held-out meshes and pairs"
        " (DESIGN.md section 6). Without --fcn a quick chart FCN is trained first.",
    )
    ev.add_argument("--checkpoint", required=True, help="checkpoint (RUN/checkpoint-last.pt)")
    ev.add_argument("--data", required=True, help="the dataset directory it was trained on")
    ev.add_argument("--fcn", help="chart FCN from 'rank3dgan train-fcn' (default: train one now)")
    ev.add_argument("--out", help="also write results.json, report.md and plots here")
    ev.add_argument("--samples", type=int, help="generated meshes (default 256)")
    ev.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument(
        "--no-calibration",
        action="store_true",
        help="ignore the model's slider calibration (sweep G's own r from -1 to 1)",
    )
    ev.set_defaults(func=_cmd_evaluate)

    fcn = sub.add_parser(
        "train-fcn",
        help="train the chart segmentation FCN whose features mean-FID compares",
        description="Train the circular-padding chart FCN on a dataset's part labels and save"
        " a weights-only checkpoint for 'rank3dgan evaluate --fcn'.",
    )
    fcn.add_argument("--data", required=True, help="dataset directory")
    fcn.add_argument("--out", required=True, help="FCN checkpoint to write (e.g. fcn.pt)")
    fcn.add_argument("--steps", type=int, help="optimiser steps (default 300)")
    fcn.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    fcn.add_argument("--json", action="store_true", help="print a JSON summary")
    fcn.set_defaults(func=_cmd_train_fcn)


def _cmd_inspect(args: argparse.Namespace) -> int:
    from rank3dgan.data.inspect import inspect_dataset

    info = inspect_dataset(args.data, args.out, args.count)
    if args.json:
        print(json.dumps(info))
        return 0
    print(info["summary"])
    for row in info["attributes"]:
        print(
            f"  {row['attribute']}: min {row['min']:.3f}, mean {row['mean']:.3f},"
            f" max {row['max']:.3f}"
        )
    print(f"pictures: {info['pictures']['meshes']}, {info['pictures']['charts']}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from rank3dgan.trained import export_model

    extra = {"note": args.note} if args.note else None
    out = export_model(args.checkpoint, args.out, extra, half=args.half)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from rank3dgan.viewer import serve

    serve(args.checkpoint, host=args.host, port=args.port, device=args.device)
    return 0


def _add_viewer_parser(sub: argparse._SubParsersAction) -> None:
    view = sub.add_parser(
        "view",
        help="serve a web page with one slider per attribute over a trained model",
        description="Serve a browser page (viser) showing G(z, r) live: a slider per attribute,"
        " a seed for z, mesh upload to edit, OBJ/GLB download and the generate command that"
        " reproduces the mesh. Needs the viewer extra: pip install 'rank3dgan[viewer]'.",
    )
    view.add_argument("--checkpoint", required=True, metavar="CKPT", help="trained checkpoint")
    view.add_argument("--port", type=int, default=8080, help="port (8080; the next free one)")
    view.add_argument(
        "--host", default="127.0.0.1", help="address to bind (127.0.0.1: this machine only)"
    )
    view.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    view.set_defaults(func=_cmd_view)


def build_parser() -> argparse.ArgumentParser:
    """The ``rank3dgan`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="rank3dgan",
        description="Rank3DGAN: 3D meshes whose attributes follow sliders, learned from pairs.",
    )
    parser.add_argument("--version", action="version", version=f"rank3dgan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    charts = sub.add_parser(
        "charts",
        help="flatten a mesh into multi-chart tensors (and 'charts roundtrip MESH')",
        description="Flatten a mesh into multi-chart tensors (K, 3, n, n). See also"
        " 'rank3dgan charts roundtrip MESH ...' for the mesh -> charts -> mesh error.",
    )
    _add_structure_options(charts)
    charts.add_argument("--out", required=True, help="output .npz")
    charts.add_argument("--png", help="also write a false-colour picture of the charts")
    charts.add_argument("--json", action="store_true", help="print a JSON summary")
    charts.set_defaults(func=_cmd_charts)

    rt = sub.add_parser(
        "charts-roundtrip",
        help=argparse.SUPPRESS,
        prog="rank3dgan charts roundtrip",
        description="Round trip mesh -> charts -> mesh; reports the per-vertex error in mm."
        " Give a MESH with its --landmarks/--triplets, or --data DIR for a dataset's meshes.",
    )
    _add_structure_options(rt, optional_mesh=True)
    rt.add_argument("--data", help="dataset directory (made by 'rank3dgan prepare')")
    rt.add_argument("--count", type=int, default=16, help="meshes drawn with --data (16)")
    rt.add_argument(
        "--flatten",
        choices=("template", "per-mesh"),
        default="template",
        help="with --data: charts through the template's flattening (what training uses) or"
        " each mesh's own",
    )
    rt.add_argument("--seed", type=int, default=0, help="which meshes --data draws")
    rt.add_argument(
        "--units",
        choices=("m", "dm", "cm", "mm"),
        default="m",
        help="length unit of the mesh (errors are reported in millimetres; default m)",
    )
    rt.add_argument("--json", action="store_true", help="print one JSON object")
    rt.set_defaults(func=_cmd_roundtrip)

    prep = sub.add_parser(
        "prepare",
        help="build a dataset directory (meshes, attributes, pairs) from a source",
        description="Build a dataset directory from a mesh source: anny-body, anny-body-lite,"
        " anny-face, anny-arms (built in), folder, pca-npz, bfm2009, bfm2017 (your files).",
    )
    prep.add_argument("--source", required=True, help="source name (e.g. anny-body-lite)")
    prep.add_argument("--out", required=True, help="dataset directory to create")
    prep.add_argument("--meshes", type=int, help="number of meshes N (source default)")
    prep.add_argument("--pairs", type=int, help="number of pairs P (source default)")
    prep.add_argument(
        "--attributes", nargs="+", help="ranked attributes (default: the source's first)"
    )
    prep.add_argument("--holdout", type=float, default=0.1, help="held-out fraction (0.1)")
    prep.add_argument(
        "--label-noise", type=float, default=0.0, help="fraction of training labels flipped"
    )
    prep.add_argument("--seed", type=int, default=0, help="random seed (0)")
    prep.add_argument("--chart-size", type=int, help="chart size recorded for training")
    prep.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    prep.add_argument("--path", help="input file or folder (folder, pca-npz, bfm2009, bfm2017)")
    prep.add_argument("--structure", help="structure JSON (landmarks and triplets)")
    prep.add_argument("--components", type=int, help="PCA components used (pca/bfm sources)")
    prep.add_argument("--scale", type=float, help="unit scale of the model's coordinates")
    prep.add_argument("--lite", action="store_true", help="anny-arms on the lite body")
    prep.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE", help="source option"
    )
    prep.add_argument("--batch", type=int, default=512, help="meshes generated per step")
    prep.add_argument("--quiet", action="store_true", help="no progress output")
    prep.set_defaults(func=_cmd_prepare)

    insp = sub.add_parser(
        "inspect",
        help="describe a dataset directory and render a few meshes and their charts",
        description="Print what a dataset holds and write meshes.png and charts.png.",
    )
    insp.add_argument("data", help="dataset directory")
    insp.add_argument("--out", help="folder for the pictures (out/inspect/<name>)")
    insp.add_argument("--count", type=int, default=6, help="meshes in the picture (6)")
    insp.add_argument("--json", action="store_true", help="print one JSON object")
    insp.set_defaults(func=_cmd_inspect)

    export = sub.add_parser(
        "export-model",
        help="slim copy of a training checkpoint for generation (no optimiser state)",
        description="Write a slim copy of a checkpoint holding only what generation, editing,"
        " evaluation and the viewer need (drops optimiser and RNG states).",
    )
    export.add_argument("checkpoint", help="training checkpoint (e.g. RUN/checkpoint-last.pt)")
    export.add_argument("out", help="the .pt file to write")
    export.add_argument("--note", help="free text stored in the file's info")
    export.add_argument(
        "--half", action="store_true", help="store weights as float16 (half the size)"
    )
    export.set_defaults(func=_cmd_export)
    _add_train_parser(sub)
    _add_apps_parsers(sub)
    _add_evaluation_parsers(sub)
    _add_viewer_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rank3dgan`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["charts", "roundtrip"]:
        argv = ["charts-roundtrip", *argv[2:]]
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except USER_ERRORS as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"rank3dgan: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rank3dgan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
