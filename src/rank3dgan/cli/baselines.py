"""``rank3dgan baseline train``: the comparison systems' command."""

from __future__ import annotations

import argparse
import json
import sys

from rank3dgan.cli.options import key_values


def _cmd_baseline_train(args: argparse.Namespace) -> int:
    from rank3dgan.baselines import resolve_config, train_baseline

    overrides = key_values(args.set or [], "--set")
    if args.steps is not None:
        overrides["steps"] = args.steps
    if args.dry_run:
        print(json.dumps(resolve_config(args.kind, args.preset, overrides), indent=2))
        return 0
    if args.data is None:
        raise ValueError("give --data DIR (a dataset directory from `rank3dgan prepare`)")

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    path = train_baseline(
        args.kind,
        args.data,
        args.out,
        preset=args.preset,
        overrides=overrides,
        device=args.device,
        overwrite=args.overwrite,
        log=None if args.quiet else log,
    )
    print(f"wrote {path}")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``baseline`` command group."""
    from rank3dgan.baselines import KINDS

    base = sub.add_parser(
        "baseline",
        help="train a comparison system (linear, gmm, voxel, atlasnet) on a prepared dataset",
        description="The paper's comparison systems and the linear anchor. A baseline"
        " checkpoint works with generate and evaluate; linear and gmm ones (template faces) also"
        " with"
        " edit, transfer and view.",
    )
    group = base.add_subparsers(dest="baseline_command", metavar="COMMAND")
    tr = group.add_parser(
        "train",
        help="train a baseline and write RUN/checkpoint-last.pt and RUN/record.json",
        description="presets: linear, linear-orthogonal (linear); gmm, gmm-orthogonal (gmm);"
        " cpu-voxel, paper-voxel64"
        " (voxel); cpu-atlasnet, paper-atlasnet (atlasnet); the first of each kind is its"
        " default",
    )
    tr.add_argument("--kind", required=True, help=f"which system: {', '.join(KINDS)}")
    tr.add_argument("--data", help="dataset directory (required unless --dry-run)")
    tr.add_argument("--out", default="run-baseline", help="run directory")
    tr.add_argument("--preset", metavar="NAME", help="preset (default: the kind's first)")
    tr.add_argument("--steps", type=int, help="training steps (voxel, atlasnet)")
    tr.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    tr.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a config field (repeat)"
    )
    tr.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    tr.add_argument("--dry-run", action="store_true", help="print the resolved config")
    tr.add_argument("--quiet", action="store_true", help="no progress lines")
    tr.set_defaults(func=_cmd_baseline_train)
    base.set_defaults(func=lambda args: base.print_help() or 2)
