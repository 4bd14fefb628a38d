"""``rank3dgan structure propose``: landmarks and triplets for meshes of a new topology."""

from __future__ import annotations

import argparse
import json


def _cmd_propose(args: argparse.Namespace) -> int:
    from rank3dgan.data.propose_structure import propose_structure_file

    summary = propose_structure_file(
        args.mesh,
        args.out,
        n_landmarks=args.landmarks,
        seed=args.seed,
        png=args.png,
        overwrite=args.overwrite,
        size=args.size,
        max_landmarks=args.max_landmarks,
    )
    if args.json:
        print(json.dumps(summary))
        return 0
    groups = "quadruplet" if summary["kind"] == "disk" else "triplets"
    print(
        f"wrote {summary['out']}: {summary['kind']}, {summary['landmarks']} landmarks,"
        f" {summary['charts']} {groups}; no flipped triangle, every vertex covered, rigid;"
        f" round trip {100 * summary['roundtrip_mean_fraction']:.2f} % of the mesh's size"
    )
    print(f"look at {summary['png']}: the red balls are the landmarks")
    if summary["builtin_topology"]:
        print(
            f"note: the mesh has the {summary['builtin_topology']} topology, whose shipped"
            " structure prepare uses when the folder has no structure file"
        )
    return 0


def _cmd_help(parser: argparse.ArgumentParser):  # noqa: ANN202
    def show(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return show


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``structure`` group and its ``propose`` subcommand."""
    group = sub.add_parser(
        "structure",
        help="chart structures for your own meshes ('structure propose MESH_OR_DIR')",
        description="Chart structures (landmarks and triplets) for meshes of your own topology.",
    )
    group.set_defaults(func=_cmd_help(group))
    commands = group.add_subparsers(dest="structure_command", metavar="COMMAND")
    propose = commands.add_parser(
        "propose",
        help="propose landmarks and triplets and write structure.json with a picture",
        description="Place landmarks at a mesh's extremities (farthest-point sampling along its"
        " edges, more where a thin part needs them) and choose triplets whose charts pass the"
        " checks of 'rank3dgan charts roundtrip' (no flipped triangle, every vertex covered,"
        " rigid); a disk mesh gets one quadruplet on its boundary. Writes the structure file"
        " and a picture of the landmarks to check by eye.",
    )
    propose.add_argument(
        "mesh", metavar="MESH_OR_DIR", help="a mesh (OBJ, PLY, OFF) or a folder of meshes"
        " (its first mesh by name, the template prepare uses)"
    )  # fmt: skip
    propose.add_argument("--out", required=True, help="structure file to write (.json)")
    propose.add_argument(
        "--landmarks",
        type=int,
        default=8,
        metavar="N",
        help="sphere meshes: landmarks placed first (8; more are added where the charts need"
        " them); a disk always has 4",
    )
    propose.add_argument(
        "--seed",
        type=int,
        help="start from a random vertex drawn with this seed (default: the most extreme"
        " vertex), for another proposal",
    )
    propose.add_argument("--png", help="picture of the landmarks (default: --out with .png)")
    propose.add_argument(
        "--size", type=int, default=64, help="chart size of the round-trip check (64)"
    )
    propose.add_argument(
        "--max-landmarks", type=int, default=64, help="most landmarks before giving up (64)"
    )
    propose.add_argument("--overwrite", action="store_true", help="replace existing files")
    propose.add_argument("--json", action="store_true", help="print a JSON summary")
    propose.set_defaults(func=_cmd_propose)
