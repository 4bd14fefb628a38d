"""Ranking accuracy of rank scores on labelled pairs, overall and binned by attribute gap."""

from __future__ import annotations

import numpy as np

from rank3dgan.evaluation.registry import EvaluationError, register_metric


@register_metric
def ranking_accuracy(
    scores_i: np.ndarray,
    scores_j: np.ndarray,
    labels: np.ndarray,
    gaps: np.ndarray | None = None,
    n_bins: int = 4,
) -> dict:
    """Fraction of pairs ordered correctly by a score, for one attribute.

    Args:
        scores_i, scores_j: scores of the pair's two meshes, shape (P,).
        labels: shape (P,) int: 1 = i has more, 0 = less, -1 = not compared (ignored).
        gaps: |attribute_i - attribute_j|, shape (P,), to bin the accuracy by (optional).
        n_bins: equal-count bins of the gap.

    Returns:
        ``{"accuracy", "pairs", "by_gap": [{"gap_low", "gap_high", "pairs", "accuracy"}]}``;
        a tie in score counts as half right. ``accuracy`` is None without compared pairs.
    """
    si, sj = np.asarray(scores_i, np.float64), np.asarray(scores_j, np.float64)
    lab = np.asarray(labels)
    if not (si.shape == sj.shape == lab.shape) or si.ndim != 1:
        raise EvaluationError(
            f"scores and labels must be (P,), got {si.shape}, {sj.shape}, {lab.shape}"
        )
    keep = lab >= 0
    si, sj, lab = si[keep], sj[keep], lab[keep]
    right = np.where(si == sj, 0.5, ((si > sj) == (lab == 1)).astype(float))
    out: dict = {"accuracy": float(right.mean()) if len(right) else None, "pairs": int(len(right))}
    if gaps is not None and len(right):
        g = np.asarray(gaps, np.float64)[keep]
        edges = np.unique(np.quantile(g, np.linspace(0, 1, n_bins + 1)))
        bins = []
        for b, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            last = b == len(edges) - 2
            inside = (g >= lo) & ((g <= hi) if last else (g < hi))
            accuracy = float(right[inside].mean()) if inside.any() else None
            bins.append(
                {"gap_low": float(lo), "gap_high": float(hi), "pairs": int(inside.sum()),
                 "accuracy": accuracy}
            )  # fmt: skip
        out["by_gap"] = bins
    return out
