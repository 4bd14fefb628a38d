"""Where G starts, before any training (the distribution issue, round five).

    python benchmarks/latent_starts.py --data data/lite3000 [--samples 300]

For each ``latent_start`` (``rank3dgan.models.latent_start``) fitted to the training meshes'
64 whitened PCA coefficients as ``rank3dgan train`` fits it, draws ``--samples`` meshes of
the start alone (G's MLP at zero; for ``conditional``, fitted on ``--attributes``' scores,
each draw at its own uniform r in [-1, 1] as ``generate --random-r`` draws) and prints one
JSON line: COV, 1-NNA and MMD against as many held-out meshes, and the mean / median /
95th-percentile distance to the nearest of 1,000 training meshes over the held-out meshes'
own (per-vertex).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch


def main() -> None:
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.distribution import mesh_distances
    from rank3dgan.evaluation.sample_distribution import set_metrics
    from rank3dgan.models.basis import LinearBasis
    from rank3dgan.models.latent_start import LatentStart, parse_start
    from rank3dgan.training.slider import dataset_scorer

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--starts", nargs="+", default=["gaussian", "marginals", "mixture:10"])
    parser.add_argument(
        "--attributes", nargs="+", default=None,
        help="the conditional start's attributes (default: all of the dataset's)",
    )  # fmt: skip
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = load_dataset(args.data)
    rng = np.random.default_rng(0)
    train = np.flatnonzero(dataset.mesh_split == 0)
    held_idx = np.flatnonzero(dataset.mesh_split == 1)
    verts = torch.as_tensor(np.asarray(dataset.verts[train], np.float32))
    basis = LinearBasis.fit(verts, min(64, len(train) - 1))
    values = basis.coefficients(verts)  # (N, K)
    n = min(args.samples, len(held_idx))
    held = np.asarray(dataset.verts[np.sort(rng.choice(held_idx, n, replace=False))], np.float32)
    ref = np.asarray(dataset.verts[np.sort(rng.choice(train, 1000, replace=False))], np.float32)
    unit = float(mesh_distances(held, ref).min(axis=1).mean())
    d_hh = mesh_distances(held, held)
    z = torch.randn(n, basis.size + 1, generator=torch.Generator().manual_seed(0))
    attributes = tuple(args.attributes or dataset.attribute_names)
    r = torch.rand(n, len(attributes), generator=torch.Generator().manual_seed(1)) * 2 - 1
    scores = None
    for kind in args.starts:
        conditional = parse_start(kind)[0] == "conditional"
        if conditional:
            if scores is None:
                scores = dataset_scorer(dataset, attributes).score(verts)  # (N, A)
            start = LatentStart(kind, basis.size, len(attributes))
            start.fit(values, seed=0, scores=scores)
        else:
            start = LatentStart(kind, basis.size).fit(values, seed=0)
        with torch.no_grad():
            gen = basis.meshes(start(z, r)).numpy()
        m = set_metrics(mesh_distances(gen, gen), mesh_distances(gen, held), d_hh)
        near = mesh_distances(gen, ref).min(axis=1) / unit
        print(json.dumps({
            "data": args.data, "start": kind, "samples": n,
            "attributes": list(attributes) if conditional else [], "cov": m["cov"],
            "one_nna": m["one_nna"], "mmd_mm": m["mmd_mm"],
            "nearest_ratio_mean": float(near.mean()),
            "nearest_ratio_median": float(np.median(near)),
            "nearest_ratio_p95": float(np.quantile(near, 0.95)),
        }))  # fmt: skip


if __name__ == "__main__":
    main()
