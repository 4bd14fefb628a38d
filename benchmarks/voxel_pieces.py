"""How many voxel shapes are one piece: real meshes voxelised on the voxel baseline's grid, and
(given a checkpoint) the voxel baseline's random samples (the distribution issue).

    python benchmarks/voxel_pieces.py --data data/lite3000 [--checkpoint RUN/checkpoint-last.pt]

Prints JSON: per set, the fraction of shapes whose largest face-connected part holds >= 90% of
the occupied cells, and the mean share of that part.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--checkpoint", help="a voxel baseline checkpoint")
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--resolution", type=int, default=32)
    args = parser.parse_args()
    from rank3dgan.baselines.voxel import VoxelConfig, grid_box, voxelize_all
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.pieces import largest_part_share, one_piece_fraction

    ds = load_dataset(args.data)
    held = np.asarray(ds.verts[np.flatnonzero(ds.mesh_split == 1)[: args.count]], np.float64)
    train = np.asarray(ds.verts[np.flatnonzero(ds.mesh_split == 0)], np.float64)
    lo, hi = grid_box(train, VoxelConfig().margin)
    real = largest_part_share(voxelize_all(held, ds.faces, lo, hi, args.resolution))
    out = {"data": args.data, "resolution": args.resolution, "threshold": 0.9,
           "real": {"count": len(real), "one_piece": one_piece_fraction(real),
                    "mean_largest_share": float(real.mean())}}  # fmt: skip
    if args.checkpoint:
        from rank3dgan.baselines import load_baseline

        model = load_baseline(args.checkpoint)
        z = model.sample_latents(args.count, seed=0)
        r = torch.rand(args.count, model.num_attributes, generator=torch.Generator().manual_seed(0))
        gen = largest_part_share(model.occupancy(z, r * 2 - 1).cpu().numpy())
        out["generated"] = {"checkpoint": args.checkpoint, "count": len(gen),
                            "one_piece": one_piece_fraction(gen),
                            "mean_largest_share": float(gen.mean())}  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()
