"""How precisely the quantile calibration places the slider's ends, by the number of codes.

    python benchmarks/calibration_codes.py --checkpoint models/body-weight-gender-cpu.pt \
        --data data/lite-wg [--codes 64 256 1024 --seeds 0 1 2 3 --check 4096]

The calibration (``fit_quantile_calibration``) puts the user's r = -1 / +1 where the median
score of G(z, r) over ``codes`` latents reaches the real 4th / 96th percentile score. That
median is an estimate: near the ends the real scores are sparse, so a small error in the median
score is a large error in its quantile. For each number of codes and each seed this script
fits the calibration and measures, on ``check`` other latents (seed 1000), the real quantile of
the median score at the user's r = -1 and +1. Prints one JSON object: per attribute and number
of codes, those quantiles per seed, their mean absolute error from 0.04 / 0.96, and the fit's
seconds. One thread.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch


def main() -> None:
    from rank3dgan.data import load_dataset
    from rank3dgan.trained import load_checkpoint
    from rank3dgan.trained.scorer import QUANTILE_ENDS
    from rank3dgan.training.calibration import fit_quantile_calibration
    from rank3dgan.training.slider import dataset_scorer

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True, help="the dataset the model was trained on")
    parser.add_argument("--codes", type=int, nargs="+", default=[64, 256, 1024])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--check", type=int, default=4096, help="latents of the measurement")
    args = parser.parse_args()
    torch.set_num_threads(1)

    model = load_checkpoint(args.checkpoint, calibrated=False)
    attributes = model.attribute_names
    scorer = dataset_scorer(load_dataset(args.data), attributes)
    z_check = torch.randn(
        args.check, model.latent_dim, generator=torch.Generator().manual_seed(1000)
    )
    out: dict = {"checkpoint": args.checkpoint, "check_latents": args.check}
    out["attributes"] = {name: {} for name in attributes}
    meshes = model.generator_meshes
    for codes in args.codes:
        rows = {name: {"low": [], "high": [], "seconds": []} for name in attributes}
        for seed in args.seeds:
            t0 = time.perf_counter()
            cal, _ = fit_quantile_calibration(
                meshes, scorer, model.latent_dim, model.device, count=codes,
                seed=seed,
            )  # fmt: skip
            seconds = time.perf_counter() - t0
            for a, name in enumerate(attributes):
                for key, end in (("low", 0), ("high", -1)):
                    r = torch.zeros(args.check, len(attributes))
                    r[:, a] = cal.model[a][end]
                    with torch.no_grad():
                        s = torch.cat([
                            scorer.score(meshes(z_check[i : i + 512], r[i : i + 512]))
                            for i in range(0, args.check, 512)
                        ])  # fmt: skip
                    median = s.median(dim=0).values[None]  # (1, A)
                    rows[name][key].append(float(scorer.quantile_of_score(median)[0, a]))
                rows[name]["seconds"].append(seconds / len(attributes))
        for name in attributes:
            low, high = np.array(rows[name]["low"]), np.array(rows[name]["high"])
            err = np.r_[np.abs(low - QUANTILE_ENDS[0]), np.abs(high - QUANTILE_ENDS[1])]
            out["attributes"][name][str(codes)] = {
                "low_quantile": low.round(4).tolist(),
                "high_quantile": high.round(4).tolist(),
                "mean_abs_error": float(err.mean()),
                "max_abs_error": float(err.max()),
                "seconds_per_attribute": float(np.mean(rows[name]["seconds"])),
            }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
