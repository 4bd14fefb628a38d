"""``rank3dgan charts`` and ``rank3dgan charts roundtrip``: flatten a mesh, its round trip."""

from __future__ import annotations

import argparse
import json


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


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``charts`` and ``charts roundtrip`` (parsed as ``charts-roundtrip``) subcommands."""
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

    # No help=: a sub-parser added without one is left out of 'rank3dgan --help' (help=SUPPRESS
    # would list it as '==SUPPRESS=='); main() rewrites 'charts roundtrip' to this name.
    rt = sub.add_parser(
        "charts-roundtrip",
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
