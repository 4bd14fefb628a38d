"""``rank3dgan prepare`` and ``rank3dgan inspect``: build and describe dataset directories."""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from rank3dgan.cli.options import key_values


def _cmd_prepare(args: argparse.Namespace) -> int:
    from rank3dgan.data import DatasetWarning, prepare_dataset, summary

    options = key_values(args.option, "--option")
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
    if args.spread is not None:
        options["spread"] = args.spread

    def progress(done: int, total: int) -> None:
        if not args.quiet:
            print(f"\rprepare: {done}/{total} meshes", end="", file=sys.stderr, flush=True)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DatasetWarning)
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
            pair_gap=args.pair_gap,
            batch=args.batch,
            progress=progress,
        )
    if not args.quiet:
        print(file=sys.stderr)
    for warning in caught:  # ours as one line each, any other as Python shows it
        if issubclass(warning.category, DatasetWarning):
            print(f"rank3dgan: warning: {warning.message}", file=sys.stderr)
        else:
            warnings.showwarning(
                warning.message, warning.category, warning.filename, warning.lineno
            )
    print(summary(ds))
    return 0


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


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``prepare`` and ``inspect`` subcommands."""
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
    prep.add_argument(
        "--pair-gap",
        type=float,
        metavar="GAP",
        help="draw pairs over the whole range, the two meshes at least GAP apart in the "
        "attribute's quantiles (0 < GAP <= 0.5), instead of from its opposite ends",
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
        "--spread",
        choices=("ends", "range"),
        help="anny sources: ranked attributes from the two ends of their ranges (the paper's"
        " [0, 0.3] and [0.7, 1], the default) or uniformly over the whole range",
    )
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
