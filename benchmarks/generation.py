"""Benchmark generation: latency of G(z, r) + lift to a mesh at batch 1 and 64, and throughput.

Prints one JSON object. With ``--checkpoint`` it times the trained model (EMA generator,
denormalisation, cone-smoothed lift); without, a freshly built, untrained generator of the
``cpu-body`` training preset on the lite anny template's operators (the same cost).

    .venv/bin/python benchmarks/generation.py [--checkpoint RUN/checkpoint-last.pt]
        [--device cpu] [--repeats 20] [--threads N]
"""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING

import numpy as np

from common import machine, make_parser

if TYPE_CHECKING:
    import torch


def timed(fn, repeats: int, device: torch.device) -> dict:
    """Median and best wall time of ``fn()`` in ms, after two warm-up calls."""
    import torch

    for _ in range(2):
        fn()
    times = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t)
    return {"median_ms": 1e3 * float(np.median(times)), "best_ms": 1e3 * float(np.min(times))}


def fresh_model(device: torch.device):
    """Untrained cpu-body generator and the lite template's lift: (G, lift, info)."""
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.data.anny_sources import AnnyBodySource
    from rank3dgan.geometry.torch_ops import to_torch_sparse
    from rank3dgan.models import build_models
    from rank3dgan.training.config import TRAIN_PRESETS

    template = AnnyBodySource(lite=True).template()
    preset = TRAIN_PRESETS["cpu-body"]
    n = preset.chart_size
    ops = build_chart_operators(template.verts, template.faces, template.structure, n)
    k = template.structure.n_charts
    config = preset.model(k, n, template.structure.kind, len(preset.attributes))
    generator = build_models(config).generator.to(device).eval().requires_grad_(False)
    lift = to_torch_sparse(ops.lift_generated, device)
    info = {"model": "untrained cpu-body preset", "charts": k, "chart_size": n,
            "vertices": len(template.verts)}  # fmt: skip
    return generator, lift, info


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--checkpoint", help="a trained checkpoint (default: untrained cpu-body)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: torch's)")
    args = parser.parse_args()
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    from rank3dgan.geometry.torch_ops import lift_charts
    from rank3dgan.models import count_parameters

    if args.checkpoint:
        from rank3dgan.trained import load_checkpoint

        model = load_checkpoint(args.checkpoint, device)
        generator, lift = model.generator, model.lift
        latent, attrs = model.latent_dim, model.num_attributes
        info = {"model": args.checkpoint, "step": model.step, "charts": model.structure.n_charts,
                "chart_size": model.chart_size, "vertices": len(model.template_verts)}  # fmt: skip

        def mesh_fn(z, r):
            return model.meshes(z, r)

        def g_fn(z, r):
            return model.generate(z, r)
    else:
        generator, lift, info = fresh_model(device)
        latent, attrs = generator.config.latent_dim, generator.config.num_attributes

        def g_fn(z, r):
            return generator(z, r).charts

        def mesh_fn(z, r):
            return lift_charts(lift, g_fn(z, r))

    info["generator_parameters"] = count_parameters(generator)
    results: dict = {
        "machine": {
            **machine(),
            "torch_threads": torch.get_num_threads(),
            "device": str(device),
            "cuda": torch.cuda.get_device_name(0) if device.type == "cuda" else None,
        },  # fmt: skip
        **info,
    }
    with torch.no_grad():
        for batch in (1, 64):
            z = torch.randn(batch, latent, device=device)
            r = torch.rand(batch, attrs, device=device) * 2 - 1
            charts = g_fn(z, r)
            total = timed(lambda z=z, r=r: mesh_fn(z, r), args.repeats, device)
            g_only = timed(lambda z=z, r=r: g_fn(z, r), args.repeats, device)
            lift_only = timed(lambda c=charts: lift_charts(lift, c), args.repeats, device)
            results[f"batch{batch}"] = {
                "g_plus_lift_ms": total["median_ms"],
                "g_plus_lift_best_ms": total["best_ms"],
                "g_ms": g_only["median_ms"],
                "lift_ms": lift_only["median_ms"],
                "meshes_per_s": batch / (total["median_ms"] / 1e3),
            }
    results["target_batch1_ms"] = 50.0
    results["target_met"] = results["batch1"]["g_plus_lift_ms"] <= 50.0
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
