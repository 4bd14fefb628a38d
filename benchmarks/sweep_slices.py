"""Where a several-attribute model's sweeps leave the data (the editing issue's face plane).

    python benchmarks/sweep_slices.py --checkpoint models/face-age-gender-cpu.pt \
        --data data/face-ag [--latents 16 --steps 7 --hold -0.1 0.1]

``evaluate`` sweeps one slider with the others at r = 0, their median. This script asks whether
that slice is sparse in the real data or the model's own failure, and prints one JSON object:

- ``real``: per attribute, the held-out meshes' distance to the nearest of 1,000 training
  meshes over the mean held-out distance (the unit), by quintile of that attribute's true value,
  and for the held-out meshes whose other attributes lie within 0.15 of their median quantile
  (the slice ``evaluate``'s sweeps hold);
- ``model``: per attribute, the sweep's mean nearest-real ratio (and its ends') with the other
  sliders at 0 (``evaluate``'s sweep), at a uniform random r per latent, held along the
  sweep (a random sample's slider moved), and at each ``--hold`` value.

Per-vertex distances; one thread.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch


def quantile_ranks(values: np.ndarray) -> np.ndarray:
    """(N,) values -> (N,) their ranks over N - 1, in [0, 1]."""
    return np.argsort(np.argsort(values, kind="stable"), kind="stable") / (len(values) - 1)


def main() -> None:
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.distribution import mesh_distances
    from rank3dgan.trained import load_checkpoint

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--latents", type=int, default=16)
    parser.add_argument("--steps", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--hold", type=float, nargs="*", default=[],
        help="also sweep with the other sliders held at each of these r (e.g. -0.1 0.1)",
    )  # fmt: skip
    args = parser.parse_args()
    torch.set_num_threads(1)

    ds = load_dataset(args.data)
    rng = np.random.default_rng(args.seed)
    train = np.flatnonzero(ds.mesh_split == 0)
    held = np.sort(rng.choice(np.flatnonzero(ds.mesh_split == 1), 300, replace=False))
    ref = np.asarray(ds.verts[np.sort(rng.choice(train, 1000, replace=False))], np.float32)
    held_near = mesh_distances(np.asarray(ds.verts[held], np.float32), ref).min(axis=1)
    unit = float(held_near.mean())
    names = list(ds.attribute_names)
    truth = np.asarray(ds.attributes)[held]  # (300, A)
    q = np.stack([quantile_ranks(truth[:, a]) for a in range(len(names))], axis=1)
    real = {}
    for a, name in enumerate(names):
        quintiles = [held_near[(q[:, a] >= lo) & (q[:, a] < lo + 0.2 + 1e-9)] for lo in
                     np.arange(0.0, 1.0, 0.2)]  # fmt: skip
        others = [b for b in range(len(names)) if b != a]
        at_median = np.abs(q[:, others] - 0.5).max(axis=1) < 0.15 if others else np.ones(300, bool)
        real[name] = {
            "by_quintile": [round(float(x.mean() / unit), 3) for x in quintiles],
            "others_at_median": round(float(held_near[at_median].mean() / unit), 3),
            "meshes_at_median": int(at_median.sum()),
        }

    model = load_checkpoint(args.checkpoint)
    m, k = args.latents, args.steps
    z = model.sample_latents(m, seed=args.seed + 1)
    zz = z.repeat_interleave(k, 0)
    sweep_r = torch.linspace(-1.0, 1.0, k).repeat(m)
    out = {}
    for mode in ("median", "random", *args.hold):
        g = torch.Generator().manual_seed(args.seed + 5)
        for a, name in enumerate(model.attribute_names):
            if mode == "median":
                r = torch.zeros(m * k, model.num_attributes)
            elif isinstance(mode, float):
                r = torch.full((m * k, model.num_attributes), mode)
            else:
                r = torch.rand(m, model.num_attributes, generator=g) * 2 - 1
                r = r.repeat_interleave(k, 0)
            r[:, a] = sweep_r
            with torch.no_grad():
                meshes = model.meshes(zz.to(model.device), r.to(model.device)).cpu().numpy()
            near = mesh_distances(meshes, ref).min(axis=1).reshape(m, k) / unit
            key = f"others_at_{mode:+.2f}" if isinstance(mode, float) else f"others_{mode}"
            out.setdefault(name, {})[key] = {
                "sweep": round(float(near.mean()), 3),
                "ends": round(float(near[:, [0, -1]].mean()), 3),
            }
    print(json.dumps({"checkpoint": args.checkpoint, "data": args.data, "real": real,
                      "model": out}))  # fmt: skip


if __name__ == "__main__":
    main()
