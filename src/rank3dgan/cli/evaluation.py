"""``rank3dgan evaluate`` and ``rank3dgan train-fcn``."""

from __future__ import annotations

import argparse
import json


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rank3dgan.baselines import FORMAT
    from rank3dgan.evaluation import evaluate
    from rank3dgan.trained.checkpoint import open_checkpoint

    opened = open_checkpoint(args.checkpoint)  # one read; its format picks the evaluation
    if opened.format == FORMAT:  # a baseline: mesh-level measures, no charts, FCN or encoder
        from rank3dgan.evaluation.systems import evaluate_baseline, summary_lines

        report = evaluate_baseline(opened, args.data, args.out, args.device, n_samples=args.samples)
        print(json.dumps(report) if args.json else "\n".join(summary_lines(report)))
        return 0

    report = evaluate(
        opened,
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


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``evaluate`` and ``train-fcn`` subcommands."""
    ev = sub.add_parser(
        "evaluate",
        help="mean-FID, KID, ranking accuracy, attribute control, MMD/COV/1-NNA of a checkpoint",
        description="Evaluate a checkpoint on its dataset's held-out meshes and pairs"
        " (docs/evaluation.md). Without --fcn a quick chart FCN is trained first.",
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
