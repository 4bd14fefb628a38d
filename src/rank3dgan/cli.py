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


def _add_structure_options(parser: argparse.ArgumentParser) -> None:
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
    parser.add_argument("--size", type=int, default=64, help="chart grid size n (even; 64)")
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
    from rank3dgan.charts.api import roundtrip_file

    report = roundtrip_file(args.mesh, _structure(args), args.size, args.units, args.solver)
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
        description="Round trip mesh -> charts -> mesh; reports the per-vertex error in mm.",
    )
    _add_structure_options(rt)
    rt.add_argument(
        "--units",
        choices=("m", "dm", "cm", "mm"),
        default="m",
        help="length unit of the mesh (errors are reported in millimetres; default m)",
    )
    rt.add_argument("--json", action="store_true", help="print one JSON object")
    rt.set_defaults(func=_cmd_roundtrip)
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
