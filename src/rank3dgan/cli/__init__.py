"""Command-line interface: parses arguments and calls one library function per subcommand.

One module per subcommand group (:mod:`.charts`, :mod:`.structure`, :mod:`.data`,
:mod:`.training`, :mod:`.apps`, :mod:`.evaluation`, :mod:`.viewer`, :mod:`.baselines`), each with
an ``add_parsers(sub)`` and its ``_cmd_*`` functions, which import the library only when they run
(``--help`` stays fast).

Errors the user can fix (bad mesh, bad landmarks, missing files) print one ``error:`` line and
exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rank3dgan import __version__
from rank3dgan.cli import (
    apps,
    baselines,
    charts,
    data,
    evaluation,
    labels,
    structure,
    training,
    viewer,
)

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, KeyError)


def build_parser() -> argparse.ArgumentParser:
    """The ``rank3dgan`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="rank3dgan",
        description="Rank3DGAN: 3D meshes whose attributes follow sliders, learned from pairs.",
    )
    parser.add_argument("--version", action="version", version=f"rank3dgan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for group in (charts, structure, data, labels, training, apps, evaluation, viewer, baselines):
        group.add_parsers(sub)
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
