"""Distribution metrics between generated and real meshes in correspondence (docs/evaluation.md).

The mesh distance is the mean per-vertex Euclidean distance, in millimetres (meshes share the
template, so no matching is needed). MMD and COV follow Achlioptas et al. 2018; 1-NNA follows
Yang et al. 2019 (PointFlow): ideal 0.5, 1.0 when the sets are told apart perfectly.
"""

from __future__ import annotations

import numpy as np
import torch

from rank3dgan.evaluation.registry import EvaluationError, register_metric

MM_PER_METRE = 1000.0


def _as_meshes(x: np.ndarray | torch.Tensor, name: str) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x)
    if t.dim() != 3 or t.shape[-1] != 3 or len(t) == 0:
        raise EvaluationError(f"{name}: expected vertices (N, V, 3), got {tuple(t.shape)}")
    return t.detach().to("cpu", torch.float32)


def mesh_distances(
    verts_a: np.ndarray | torch.Tensor,
    verts_b: np.ndarray | torch.Tensor,
    scale: float = MM_PER_METRE,
    budget: int = 1 << 24,
) -> np.ndarray:
    """Mean per-vertex L2 distance between every pair of meshes.

    Args:
        verts_a: shape (N_a, V, 3), metres.
        verts_b: shape (N_b, V, 3), metres, same V.
        scale: multiplies the result (default: metres -> mm).
        budget: float32 elements of the largest temporary (~64 MB by default); sets how
            many meshes of ``verts_a`` go in one pass.

    Returns:
        Distances, shape (N_a, N_b), float64.
    """
    a, b = _as_meshes(verts_a, "verts_a"), _as_meshes(verts_b, "verts_b")
    if a.shape[1] != b.shape[1]:
        raise EvaluationError(f"meshes have {a.shape[1]} and {b.shape[1]} vertices")
    out = np.empty((len(a), len(b)))
    chunk = max(1, budget // (len(b) * a.shape[1] * 3))
    with torch.no_grad():
        for s in range(0, len(a), chunk):
            d = (a[s : s + chunk, None] - b[None]).norm(dim=-1).mean(dim=-1)  # (c, N_b)
            out[s : s + chunk] = d.double().numpy()
    return out * scale


@register_metric
def mmd_cov(distances: np.ndarray) -> dict:
    """Minimum matching distance and coverage from generated-to-real distances.

    Args:
        distances: shape (N_gen, N_real), mm.

    Returns:
        ``{"mmd_mm": mean over real meshes of the distance to the nearest generated mesh,
        "cov": fraction of real meshes that are the nearest real mesh of some generated one}``.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or 0 in d.shape:
        raise EvaluationError(f"distances must be (N_gen, N_real), got {d.shape}")
    mmd = float(d.min(axis=0).mean())
    cov = len(np.unique(d.argmin(axis=1))) / d.shape[1]
    return {"mmd_mm": mmd, "cov": float(cov)}


@register_metric
def one_nna(d_gen_gen: np.ndarray, d_gen_real: np.ndarray, d_real_real: np.ndarray) -> dict:
    """Leave-one-out 1-nearest-neighbour accuracy of telling generated from real.

    Args:
        d_gen_gen: shape (N_g, N_g).
        d_gen_real: shape (N_g, N_r).
        d_real_real: shape (N_r, N_r).

    Returns:
        ``{"one_nna": overall accuracy, "one_nna_gen": on generated, "one_nna_real": on
        real}``; 0.5 when the two sets come from one distribution, 1.0 when disjoint, and
        below 0.5 (down to 0) when generated meshes copy the reference ones.
    """
    gg = np.array(d_gen_gen, dtype=np.float64)
    gr = np.asarray(d_gen_real, dtype=np.float64)
    rr = np.array(d_real_real, dtype=np.float64)
    n_g, n_r = gr.shape
    if gg.shape != (n_g, n_g) or rr.shape != (n_r, n_r) or min(n_g, n_r) < 2:
        raise EvaluationError(
            f"1-NNA needs square blocks matching {gr.shape}; got {gg.shape}, {rr.shape}"
        )
    np.fill_diagonal(gg, np.inf)
    np.fill_diagonal(rr, np.inf)
    # A sample is classified correctly when its nearest other sample is from its own set.
    # Ties count half.
    gen_own, gen_other = gg.min(axis=1), gr.min(axis=1)
    real_own, real_other = rr.min(axis=1), gr.min(axis=0)
    gen_ok = (gen_own < gen_other) + 0.5 * (gen_own == gen_other)
    real_ok = (real_own < real_other) + 0.5 * (real_own == real_other)
    return {
        "one_nna": float((gen_ok.sum() + real_ok.sum()) / (n_g + n_r)),
        "one_nna_gen": float(gen_ok.mean()),
        "one_nna_real": float(real_ok.mean()),
    }


@register_metric
def nearest_real(distances: np.ndarray) -> dict:
    """Distance of each mesh to its nearest reference mesh.

    Args:
        distances: shape (N, N_ref), mm.

    Returns:
        ``{"mean_mm", "median_mm", "p90_mm", "values": (N,) list}``.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or 0 in d.shape:
        raise EvaluationError(f"distances must be (N, N_ref), got {d.shape}")
    nearest = d.min(axis=1)
    return {
        "mean_mm": float(nearest.mean()),
        "median_mm": float(np.median(nearest)),
        "p90_mm": float(np.percentile(nearest, 90)),
        "values": nearest.tolist(),
    }
