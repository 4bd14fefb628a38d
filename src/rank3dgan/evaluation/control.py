"""Attribute control of r (docs/evaluation.md): for M latents z, sweep r over K values in
[-1, 1], measure the attribute on each generated mesh with an estimator independent of the
critic, and summarise how well the measurement follows r.

Measurements are arrays ``(M, K)``: latent m, sweep step k (r increasing with k).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata

from rank3dgan.evaluation.registry import EvaluationError, register_metric


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (average ranks for ties).

    Args:
        x, y: shape (K,).

    Returns:
        rho in [-1, 1]; 0.0 when either input is constant (a measurement that does not move
        with r shows no control, so it must not drop out of the mean as NaN would).
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1 or len(x) < 2:
        raise EvaluationError(
            f"spearman needs two (K,) arrays with K >= 2, got {x.shape}, {y.shape}"
        )
    rx, ry = rankdata(x) - (len(x) + 1) / 2, rankdata(y) - (len(y) + 1) / 2
    denom = np.sqrt((rx @ rx) * (ry @ ry))
    return float(rx @ ry / denom) if denom > 0 else 0.0


def _check_sweep(r: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.asarray(r, dtype=np.float64)
    m = np.asarray(measured, dtype=np.float64)
    if m.ndim != 2 or r.shape != (m.shape[1],) or m.shape[1] < 2:
        raise EvaluationError(
            f"expected r (K,) and measurements (M, K) with K >= 2, got {r.shape}, {m.shape}"
        )
    if not np.isfinite(m).all():
        raise EvaluationError("measurements contain NaN or inf")
    return r, m


@register_metric
def sweep_spearman(r: np.ndarray, measured: np.ndarray) -> dict:
    """Spearman rho between r and the measurement, per latent.

    Args:
        r: sweep values, shape (K,).
        measured: shape (M, K).

    Returns:
        ``{"rho_mean", "rho_sd", "rho": [M floats]}``.
    """
    r, m = _check_sweep(r, measured)
    rho = np.array([spearman(r, row) for row in m])
    return {"rho_mean": float(rho.mean()), "rho_sd": float(rho.std()), "rho": rho.tolist()}


@register_metric
def monotonic_rate(r: np.ndarray, measured: np.ndarray) -> dict:
    """Fraction of sweep steps where the measurement moves the way r does (strictly).

    Args:
        r: shape (K,), increasing.
        measured: shape (M, K).

    Returns:
        ``{"monotonic_rate": fraction of the M (K - 1) steps, "monotonic_latents": fraction of
        latents whose whole sweep is strictly monotone}``.
    """
    r, m = _check_sweep(r, measured)
    up = np.sign(np.diff(r))[None] * np.diff(m, axis=1) > 0  # (M, K - 1)
    return {"monotonic_rate": float(up.mean()), "monotonic_latents": float(up.all(axis=1).mean())}


@register_metric
def dynamic_range(measured: np.ndarray, data_spread: float) -> dict:
    """Change of the measurement from the first to the last sweep step, relative to the data.

    Args:
        measured: shape (M, K); column 0 is r = -1, column K - 1 is r = 1.
        data_spread: spread of the same measurement over real meshes (e.g. 5-95 percentile
            range), > 0.

    Returns:
        ``{"dynamic_range": mean (last - first) / spread (signed; 1.0 spans the data),
        "dynamic_range_sd", "change_mean": mean last - first, in the measurement's unit}``.
    """
    m = np.asarray(measured, dtype=np.float64)
    if m.ndim != 2 or m.shape[1] < 2:
        raise EvaluationError(f"measurements must be (M, K) with K >= 2, got {m.shape}")
    if not data_spread > 0:
        raise EvaluationError(f"data_spread must be > 0, got {data_spread}")
    change = m[:, -1] - m[:, 0]
    return {
        "dynamic_range": float(change.mean() / data_spread),
        "dynamic_range_sd": float(change.std() / data_spread),
        "change_mean": float(change.mean()),
    }


@register_metric
def leakage(r: np.ndarray, others: dict[str, np.ndarray]) -> dict:
    """How much sweeping r moves other attributes.

    The headline is |mean over latents of rho|: systematic leakage. The mean of |rho| is given
    too, but it is biased upward by noise (for K = 9 independent points E|rho| ~ 0.28), so it
    does not go to 0 even without any leakage.

    Args:
        r: sweep values, shape (K,).
        others: attribute name -> measurements (M, K).

    Returns:
        ``{name: {"leakage": |mean rho|, "abs_rho_mean": mean |rho|}}`` and ``"max"``, the
        largest leakage (0.0 when there are no other attributes).
    """
    out: dict = {}
    for name, measured in others.items():
        rho = np.asarray(sweep_spearman(r, measured)["rho"])
        out[name] = {"leakage": float(abs(rho.mean())), "abs_rho_mean": float(np.abs(rho).mean())}
    out["max"] = max((v["leakage"] for v in out.values()), default=0.0)
    return out


def data_spread(values: np.ndarray, low: float = 5.0, high: float = 95.0) -> float:
    """Robust spread of a measurement over real meshes: the ``low``-``high`` percentile range.

    Args:
        values: shape (N,).
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if len(v) < 2:
        raise EvaluationError("data spread needs at least two finite values")
    return float(np.percentile(v, high) - np.percentile(v, low))
