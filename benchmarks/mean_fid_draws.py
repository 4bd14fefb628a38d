"""Mean-FID of trained systems with its spread over draws, beside the real-vs-real floor.

One draw of 300 samples is not enough to compare two systems by mean-FID: on anny-body-lite
the real-vs-real figure of 300 training meshes against the 300 held-out ones ranges from
0.0015 to 0.031 over eight draws (its standard deviation is about its mean), because the
figure is dominated by the distance between feature means, and 300 meshes place a mean
poorly. This benchmark measures each system on ``--draws`` independent draws of
``--samples`` meshes (seeds 0, 1, ...; r ~ U(-1, 1) on the user's scale, as ``generate
--random-r``), against every held-out mesh of the dataset, and the floor on as many draws of
the same number of training meshes. It prints (and with ``--out`` writes) one JSON object:
per system the figures of every draw, their mean and standard deviation, and the ratio of
means to each other system's.

    python benchmarks/mean_fid_draws.py --data data/lite3000 --fcn runs/fcn-lite.pt \\
        --system ranked=models/body-weight-cpu.pt --system uncond=RUN/checkpoint-last.pt \\
        [--samples 2000 --draws 4] [--out benchmarks/results/mean_fid_draws.json]
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from common import add_data, add_systems, load_fcn, load_system, make_parser


def chart_features(fcn, ops, verts: np.ndarray, batch: int = 256) -> np.ndarray:
    """Per-chart FCN features of meshes on the template: (N, V, 3) metres -> (N, K, D)."""
    import torch

    out = []
    for s in range(0, len(verts), batch):
        charts = torch.from_numpy(np.asarray(ops.sample(verts[s : s + batch]), np.float32))
        out.append(fcn.features(charts).numpy())
    return np.concatenate(out)


def system_meshes(model, count: int, seed: int, batch: int = 256) -> np.ndarray:
    """``count`` random meshes (N, V, 3) of a template-topology system: z from its own
    ``sample_latents(count, seed)``, r ~ U(-1, 1) per attribute from the same seed."""
    import torch

    z = model.sample_latents(count, seed=seed)
    names = model.attribute_names
    gen = torch.Generator().manual_seed(seed)
    r = (torch.rand(count, len(names), generator=gen) * 2 - 1) if names else None
    parts = []
    for s in range(0, count, batch):
        rs = None if r is None else r[s : s + batch].to(z.device)
        parts.append(np.asarray(model.meshes(z[s : s + batch], rs).cpu(), np.float32))
    return np.concatenate(parts)


def summary(values: list[float]) -> dict:
    return {"draws": values, "mean": float(np.mean(values)), "sd": float(np.std(values))}


def main() -> None:
    parser = make_parser(__doc__)
    add_data(parser, required=True)
    parser.add_argument("--fcn", required=True, help="chart FCN of the dataset (train-fcn)")
    add_systems(parser)
    parser.add_argument("--samples", type=int, default=2000, help="meshes per draw")
    parser.add_argument("--draws", type=int, default=4)
    parser.add_argument("--out", help="also write the JSON here")
    args = parser.parse_args()

    import torch

    from rank3dgan.charts.multichart import template_operators
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.frechet import mean_fid

    t0 = time.perf_counter()
    dataset = load_dataset(args.data)
    fcn = load_fcn(args.fcn)
    ops = template_operators(
        dataset.template_verts, dataset.faces, dataset.structure, dataset.chart_size
    )
    held = np.flatnonzero(dataset.mesh_split == 1)
    train = np.flatnonzero(dataset.mesh_split == 0)
    f_held = chart_features(fcn, ops, np.asarray(dataset.verts[held], np.float32))
    n_real = min(args.samples, len(train))
    rng = np.random.default_rng(0)
    f_train = chart_features(fcn, ops, np.asarray(dataset.verts[train], np.float32))
    real = [
        mean_fid(f_train[rng.choice(len(train), n_real, replace=False)], f_held)["mean_fid"]
        for _ in range(args.draws)
    ]
    out = {
        "data": args.data,
        "fcn": args.fcn,
        "samples": args.samples,
        "real_samples": n_real,
        "held_out": len(held),
        "systems": {"real vs real": summary(real)},
    }
    for name, path in args.system:
        model = load_system(path)
        values = [
            mean_fid(chart_features(fcn, ops, system_meshes(model, args.samples, s)), f_held)[
                "mean_fid"
            ]
            for s in range(args.draws)
        ]
        out["systems"][name] = {"checkpoint": path, **summary(values)}
    means = {k: v["mean"] for k, v in out["systems"].items()}
    out["ratio_of_means"] = {a: {b: means[a] / means[b] for b in means if b != a} for a in means}
    out["seconds"] = time.perf_counter() - t0
    out["machine"] = {"cpu": platform.processor() or platform.machine(),
                      "threads": torch.get_num_threads()}  # fmt: skip
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
