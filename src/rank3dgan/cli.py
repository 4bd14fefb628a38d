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
    from rank3dgan.charts.api import roundtrip_dataset, roundtrip_file

    if (args.mesh is None) == (args.data is None):
        raise ValueError("give either a MESH file or --data DIR (a dataset directory)")
    if args.data is not None:
        report = roundtrip_dataset(
            args.data, args.size, args.count, args.flatten, args.units, args.solver, args.seed
        )
        print(json.dumps(report) if args.json else _roundtrip_line(report))
        return 0
    size = 64 if args.size is None else args.size
    report = roundtrip_file(args.mesh, _structure(args), size, args.units, args.solver)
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
