"""The mesh sets that every ``evaluate`` section measures, made the same way for all of them:
generated meshes and charts of G(z, r), real charts W @ verts, real meshes through the
pipeline, and the dataset checks they rest on (same template, which axis is up).

"Pipeline" means what a generated mesh goes through after G: real charts W @ verts are
normalised, denormalised and lifted by the cone-smoothed L, so real and generated meshes are
measured after the same smoothing (a linear estimator extrapolates off the data).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.registry import EvaluationError


def check_match(model: Any, ds: Any) -> None:
    """Check that a dataset shares the checkpoint's template (vertex count, faces, positions).

    Args:
        model: a loaded ``TrainedModel``.
        ds: a loaded dataset.

    Raises:
        EvaluationError: the templates differ; the message names the dataset.
    """
    tv = np.asarray(model.template_verts)
    if tv.shape != ds.template_verts.shape or not np.array_equal(model.faces, ds.faces):
        raise EvaluationError(
            f"{ds.path}: its template ({ds.template_verts.shape[0]} vertices) is not the "
            f"checkpoint's ({tv.shape[0]}); evaluate on the dataset the model was trained on"
        )
    if np.abs(tv - ds.template_verts).max() > 1e-4:
        raise EvaluationError(f"{ds.path}: template vertices differ from the checkpoint's")


def up_axis(ds: Any) -> int:
    """The dataset's up axis: Z for anny meshes, else the template's longest extent."""
    if str(ds.meta.get("source", "")).startswith("anny"):
        return 2  # anny is Z up
    return int(np.argmax(np.ptp(ds.template_verts, axis=0)))


def real_charts(model: Any, verts: np.ndarray) -> torch.Tensor:
    """Raw charts W @ verts (B, K, 3, n, n) in metres, on the CPU."""
    from rank3dgan.geometry.torch_ops import sample_charts

    v = torch.from_numpy(verts).to(model.device)
    with torch.no_grad():
        return sample_charts(model.sampling, v, model.chart_size).cpu()


def pipeline(model: Any, verts: np.ndarray, batch: int) -> np.ndarray:
    """Real meshes through charts -> normalise -> denormalise -> cone-smoothed lift: (N, V, 3)."""
    from rank3dgan.geometry.torch_ops import lift_charts

    out = []
    with torch.no_grad():
        for s in range(0, len(verts), batch):
            x = model.charts(torch.from_numpy(verts[s : s + batch]))
            raw = model.normalizer.denormalize(x)
            out.append(lift_charts(model.lift, raw).cpu().numpy())
    return np.concatenate(out).astype(np.float32)


def generate(
    model: Any, z: torch.Tensor, r: torch.Tensor, batch: int
) -> tuple[torch.Tensor, np.ndarray]:
    """Charts (N, K, 3, n, n) on the CPU and meshes (N, V, 3) of G(z, r)."""
    charts, verts = [], []
    with torch.no_grad():
        for s in range(0, len(z), batch):
            c, v = model.generate_both(z[s : s + batch], r[s : s + batch])
            charts.append(c.cpu())
            verts.append(v.cpu().numpy())
    return torch.cat(charts), np.concatenate(verts).astype(np.float32)
