"""``rank3dgan train``, ``rank3dgan export-model`` and ``rank3dgan calibrate``: train a model,
ship a slim copy, refit its slider on its dataset."""

from __future__ import annotations

import argparse


def _cmd_train(args: argparse.Namespace) -> int:
    from rank3dgan.training import parse_overrides, train

    overrides = parse_overrides(args.set or [])
    if args.encoder_steps is not None:
        overrides["encoder_steps"] = args.encoder_steps
    train(  # prints the final line: the checkpoint, GAN and encoder steps, time
        args.preset,
        args.data,
        args.out,
        steps=args.steps,
        device=args.device,
        resume=args.resume,
        overrides=overrides,
        dry_run=args.dry_run,
    )
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from rank3dgan.trained import export_model

    extra = {"note": args.note} if args.note else None
    out = export_model(args.checkpoint, args.out, extra, half=args.half)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from rank3dgan.training.slider import recalibrate

    record = recalibrate(
        args.checkpoint, args.data, args.out, args.overwrite, args.codes, args.recentre
    )
    offset = record.get("coefficient_offset")
    if offset is not None:
        print(f"re-centred G: its samples' mean moved {offset['mean_vertex_shift_mm']:.2f} mm")
    reached = [f"{a['reached']:.2f}" for a in record["attributes"] if "reached" in a]
    note = f"; share of the real quantile range G reaches: {', '.join(reached)}" if reached else ""
    print(f"wrote {record['out']} (quantile scale{note})")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``export-model``, ``calibrate`` and ``train`` subcommands."""
    from rank3dgan.training.config import TRAIN_PRESETS, describe_fields

    cal = sub.add_parser(
        "calibrate",
        help="refit a checkpoint's attribute scorer and slider calibration on its dataset",
        description="Fit linear rankers of the dataset's real meshes on its training pairs and"
        " map the user's r onto the real data's quantiles (r = R puts the median sample at"
        " quantile (R + 1) / 2), without training anything; writes a new checkpoint.",
    )
    cal.add_argument("checkpoint", help="a training or exported checkpoint")
    cal.add_argument("out", help="the .pt file to write")
    cal.add_argument("--data", required=True, help="the dataset the model was trained on")
    cal.add_argument(
        "--codes",
        type=int,
        help="latent codes per traced r (default: the checkpoint's"
        " calibration_codes; more place the slider's ends more precisely)",
    )
    cal.add_argument(
        "--recentre",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="refit (or, with --no-recentre, drop) G's mean offset from the real meshes'"
        " mean before calibrating (default: as the checkpoint's recentre; basis generators)",
    )
    cal.add_argument("--overwrite", action="store_true", help="replace an existing out")
    cal.set_defaults(func=_cmd_calibrate)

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
