"""The mean-FID / KID section of ``evaluate`` (docs/evaluation.md): the chart FCN it runs on (given,
or trained now) and the distances of generated and held-out charts in that FCN's features."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.config import EvalConfig
from rank3dgan.evaluation.fcn import ChartFeatureNet, load_fcn, train_fcn
from rank3dgan.evaluation.frechet import kid, mean_fid
from rank3dgan.evaluation.registry import EvaluationError


def resolve_fcn(
    fcn: Any, data_dir: Any, ds: Any, cfg: EvalConfig, device: Any
) -> tuple[ChartFeatureNet, dict]:
    """The chart FCN to measure with, and what the report says about it.

    Args:
        fcn: an FCN checkpoint path, a loaded ``ChartFeatureNet``, or None to train a quick one
            now on ``data_dir`` (``cfg.fcn_steps`` steps).
        data_dir: the dataset directory (for the quick FCN).
        ds: the loaded dataset, to check the FCN's charts and vertices against.
        cfg: sizes and seeds.
        device: where the FCN runs.

    Returns:
        ``(net, info)``: the FCN and the report's ``fcn`` entry (``source`` and its summary).

    Raises:
        EvaluationError: an FCN trained for another chart count or template.
    """
    if fcn is None:
        net, summary = train_fcn(data_dir, None, steps=cfg.fcn_steps, device=device)
        info = {"source": f"trained now ({cfg.fcn_steps} steps; quick: pass --fcn FCN.pt from "
                "`rank3dgan train-fcn` for numbers comparable across runs)", **summary}  # fmt: skip
        return net, info
    net = fcn if isinstance(fcn, ChartFeatureNet) else load_fcn(fcn, device)
    k = ds.structure.n_charts if hasattr(ds.structure, "n_charts") else None
    n_verts = net.info.get("num_vertices")
    if (k is not None and net.num_charts != k) or (
        n_verts is not None and n_verts != ds.template_verts.shape[0]
    ):
        raise EvaluationError(
            f"the FCN was trained for {net.num_charts} charts / {n_verts} vertices, the dataset "
            f"has {k} / {ds.template_verts.shape[0]}; train one on this dataset "
            "(`rank3dgan train-fcn`)"
        )
    source = str(fcn) if not isinstance(fcn, ChartFeatureNet) else "given"
    return net, {"source": source, **{k: v for k, v in net.info.items() if k != "path"}}


def fid_report(
    net: ChartFeatureNet,
    charts_real: torch.Tensor,
    charts_gen: torch.Tensor,
    cfg: EvalConfig,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """Mean-FID and KID of generated charts against held-out ones, with the real floor.

    Each of ``cfg.fid_draws`` draws splits the held-out set at random into halves A and B: the
    floor is B against A, and the matched figure as many generated meshes as B (a random subset)
    against A, so the two compare. Both are reported as the mean and SD over the draws.

    Args:
        net: the chart FCN.
        charts_real: raw charts of the held-out meshes, (H, K, 3, n, n).
        charts_gen: charts of the generated meshes, (G, K, 3, n, n).
        cfg: sizes and seeds (draws, KID subsets).
        rng: the evaluation's generator; draws the halves and the generated subsets.

    Returns:
        ``mean_fid``, ``mean_fid_per_chart``, ``mean_fid_matched`` (and ``_sd``),
        ``mean_fid_real_floor`` (and ``_sd``), ``fid_draws``, ``kid``, ``kid_real_floor`` and
        ``fid_note``.
    """
    if cfg.fid_draws < 1:
        raise EvaluationError(f"fid_draws must be at least 1, got {cfg.fid_draws}")
    f_real = net.features(charts_real).numpy()  # (H, K, D)
    f_gen = net.features(charts_gen).numpy()  # (G, K, D)
    half = len(f_real) // 2
    matched, floor = [], []
    for _ in range(cfg.fid_draws):
        perm = rng.permutation(len(f_real))
        f_a, f_b = f_real[perm[:half]], f_real[perm[half : 2 * half]]
        gen = f_gen[rng.choice(len(f_gen), min(len(f_b), len(f_gen)), replace=False)]
        matched.append(mean_fid(gen, f_a)["mean_fid"])
        floor.append(mean_fid(f_b, f_a)["mean_fid"])
    kid_args = dict(num_subsets=cfg.kid_subsets, max_subset_size=cfg.kid_subset_size, seed=cfg.seed)
    fid_all = mean_fid(f_gen, f_real)
    report: dict[str, Any] = {}
    report["mean_fid"] = fid_all["mean_fid"]
    report["mean_fid_per_chart"] = fid_all["per_chart"]
    report["mean_fid_matched"] = float(np.mean(matched))
    report["mean_fid_matched_sd"] = float(np.std(matched))
    report["mean_fid_real_floor"] = float(np.mean(floor))
    report["mean_fid_real_floor_sd"] = float(np.std(floor))
    report["fid_draws"] = cfg.fid_draws
    report["kid"] = kid(f_gen, f_real, **kid_args)
    report["kid_real_floor"] = kid(f_b, f_a, **kid_args)  # the last draw's halves
    report["fid_note"] = (
        f"mean_fid: all generated vs all held-out; over {cfg.fid_draws} random draws (mean and "
        "SD), mean_fid_matched: generated vs held-out half A with as many generated as half B; "
        "mean_fid_real_floor: half B vs half A (same sizes)"
    )
    return report
