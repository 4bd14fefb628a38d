"""Mean-FID over training: Rank3DGAN against the unconditional multi-chart GAN (paper's figure).

Trains a preset and its ``-uncond`` baseline (same code, ranking disabled) for the same steps,
and every ``--every`` steps measures mean-FID (chart FCN features, generated vs held-out real
charts). Writes ``fid_curve.json`` and ``fid_curve.png`` to ``--out`` and prints the JSON.

    .venv/bin/python benchmarks/fid_curve.py --data DIR --out DIR [--preset cpu-body]
        [--steps 2000 --every 200] [--quick]

``--quick`` shrinks the networks and runs 40 steps (a smoke run, not a result).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from common import add_data, load_fcn, machine, make_parser

QUICK = dict(
    generator_widths=(16, 16, 16, 16),
    critic_widths=(16, 16, 16, 16),
    batch_size=8,
    pair_batch_size=4,
    encoder_steps=0,
    sample_every=0,
    eval_every=1000,
)


def curve(preset, data, run, steps, every, overrides, net, real_features, samples, seed):
    """Train ``preset`` in chunks of ``every`` steps; mean-FID after each chunk."""
    import torch

    from rank3dgan.evaluation.evaluate import _generate
    from rank3dgan.evaluation.frechet import mean_fid
    from rank3dgan.training import load_checkpoint, train

    points = []
    for target in range(every, steps + 1, every):
        resume = (run / "checkpoint-last.pt").exists()
        start = time.perf_counter()
        train(preset, data, run, steps=target, overrides=overrides, resume=resume)
        seconds = time.perf_counter() - start
        model = load_checkpoint(run / "checkpoint-last.pt")
        g = torch.Generator().manual_seed(seed)
        z = torch.randn(samples, model.latent_dim, generator=g)
        r = torch.rand(samples, model.num_attributes, generator=g) * 2 - 1
        charts, _ = _generate(model, z, r, 64)
        fid = mean_fid(net.features(charts).numpy(), real_features)["mean_fid"]
        points.append({"step": target, "mean_fid": fid, "train_seconds": seconds})
        print(json.dumps({"preset": preset, **points[-1]}), flush=True)
    return points


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, points in results.items():
        ax.plot([p["step"] for p in points], [p["mean_fid"] for p in points], "o-", label=name)
    ax.set_xlabel("training step")
    ax.set_ylabel("mean-FID (chart FCN features)")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = make_parser(__doc__)
    add_data(parser, required=True)
    parser.add_argument("--out", required=True, help="output folder (runs, JSON, PNG)")
    parser.add_argument("--preset", default="cpu-body", help="ranking preset (cpu-body)")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--every", type=int, default=200)
    parser.add_argument("--samples", type=int, default=256, help="generated meshes per point")
    parser.add_argument("--fcn", help="a trained chart FCN (default: train one now)")
    parser.add_argument("--quick", action="store_true", help="tiny networks, 40 steps")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    import numpy as np

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.evaluate import _real_charts
    from rank3dgan.evaluation.fcn import train_fcn

    if args.quick:
        args.steps, args.every, args.samples = 40, 20, 64
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ds = load_dataset(args.data)
    net = load_fcn(args.fcn) if args.fcn else train_fcn(args.data, out / "fcn.pt")[0]
    held = np.flatnonzero(ds.mesh_split == 1)
    real_features = net.features(
        _real_charts(template_sampler(ds), np.asarray(ds.verts[held], dtype=np.float32))
    ).numpy()
    # The curve needs no encoder (it would train after every chunk) and no sample renders.
    overrides = QUICK if args.quick else {"encoder_steps": 0, "sample_every": 0}
    results = {}
    for preset in (args.preset, f"{args.preset}-uncond"):
        results[preset] = curve(
            preset, args.data, out / preset, args.steps, args.every, overrides, net,
            real_features, args.samples, args.seed,
        )  # fmt: skip
    plot(results, out / "fid_curve.png")
    report = {
        "machine": machine(),
        "data": str(args.data),
        "steps": args.steps,
        "every": args.every,
        "samples": args.samples,
        "curves": results,
        "png": str(out / "fid_curve.png"),
    }
    (out / "fid_curve.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


def template_sampler(ds):
    """The W of the dataset's template, in the shape ``_real_charts`` expects."""
    from types import SimpleNamespace

    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.geometry.torch_ops import to_torch_sparse

    ops = build_chart_operators(ds.template_verts, ds.faces, ds.structure, ds.chart_size)
    return SimpleNamespace(
        sampling=to_torch_sparse(ops.sampling), chart_size=ds.chart_size, device="cpu"
    )


if __name__ == "__main__":
    main()
