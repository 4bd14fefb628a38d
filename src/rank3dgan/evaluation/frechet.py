"""Feature-distribution distances: Fréchet distance (FID), kernel distance (KID), and their
per-chart means (the paper's mean-FID, docs/evaluation.md).

Features are plain arrays ``(N, D)``; per-chart features are ``(N, K, D)``.
"""

from __future__ import annotations

import numpy as np

from rank3dgan.evaluation.registry import EvaluationError, register_metric


def _check_features(x: np.ndarray, name: str, ndim: int = 2) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != ndim or len(x) < 2:
        want = "(N, D)" if ndim == 2 else "(N, K, D)"
        raise EvaluationError(f"{name}: expected features {want} with N >= 2, got {x.shape}")
    if not np.isfinite(x).all():
        raise EvaluationError(f"{name}: features contain NaN or inf")
    return x


def feature_statistics(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and (unbiased) covariance of features.

    Args:
        features: shape (N, D).

    Returns:
        ``(mu, sigma)``: shapes (D,) and (D, D).
    """
    x = _check_features(features, "features")
    return x.mean(axis=0), np.atleast_2d(np.cov(x, rowvar=False))


def frechet_distance(
    mu_a: np.ndarray, sigma_a: np.ndarray, mu_b: np.ndarray, sigma_b: np.ndarray
) -> float:
    """Fréchet distance between N(mu_a, sigma_a) and N(mu_b, sigma_b).

    ``|mu_a - mu_b|^2 + tr(sigma_a + sigma_b - 2 (sigma_a sigma_b)^(1/2))``. The trace of the
    matrix square root is computed as the sum of sqrt(eigenvalues) of the symmetric PSD matrix
    ``sigma_a^(1/2) sigma_b sigma_a^(1/2)``, which is stable for singular covariances (where
    ``scipy.linalg.sqrtm`` returns complex noise).

    Args:
        mu_a, mu_b: means, shape (D,).
        sigma_a, sigma_b: covariances, shape (D, D).

    Returns:
        The distance (>= 0 up to round-off).
    """
    w, v = np.linalg.eigh(np.asarray(sigma_a, dtype=np.float64))
    root_a = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    middle = root_a @ np.asarray(sigma_b, dtype=np.float64) @ root_a
    eig = np.linalg.eigvalsh(0.5 * (middle + middle.T))
    trace_root = np.sqrt(np.clip(eig, 0.0, None)).sum()
    diff = np.asarray(mu_a, dtype=np.float64) - np.asarray(mu_b, dtype=np.float64)
    value = diff @ diff + np.trace(sigma_a) + np.trace(sigma_b) - 2.0 * trace_root
    return float(max(value, 0.0))


@register_metric
def fid(features_a: np.ndarray, features_b: np.ndarray) -> dict:
    """Fréchet distance between two feature sets.

    Args:
        features_a: shape (N_a, D).
        features_b: shape (N_b, D).

    Returns:
        ``{"fid": float, "n_a": N_a, "n_b": N_b}``.
    """
    a = _check_features(features_a, "features_a")
    b = _check_features(features_b, "features_b")
    if a.shape[1] != b.shape[1]:
        raise EvaluationError(f"feature sizes differ: {a.shape} vs {b.shape}")
    return {"fid": frechet_distance(*feature_statistics(a), *feature_statistics(b)),
            "n_a": len(a), "n_b": len(b)}  # fmt: skip


@register_metric
def mean_fid(features_a: np.ndarray, features_b: np.ndarray) -> dict:
    """The paper's mean-FID: Fréchet distance per chart, averaged over charts.

    Args:
        features_a: per-chart features, shape (N_a, K, D).
        features_b: shape (N_b, K, D).

    Returns:
        ``{"mean_fid": float, "per_chart": [K floats], "n_a", "n_b"}``.
    """
    a = _check_features(features_a, "features_a", 3)
    b = _check_features(features_b, "features_b", 3)
    if a.shape[1:] != b.shape[1:]:
        raise EvaluationError(f"per-chart feature shapes differ: {a.shape} vs {b.shape}")
    per_chart = [
        frechet_distance(*feature_statistics(a[:, k]), *feature_statistics(b[:, k]))
        for k in range(a.shape[1])
    ]
    return {"mean_fid": float(np.mean(per_chart)), "per_chart": per_chart,
            "n_a": len(a), "n_b": len(b)}  # fmt: skip


def _polynomial_mmd2(a: np.ndarray, b: np.ndarray) -> float:
    """Unbiased MMD^2 with the cubic polynomial kernel k(x, y) = (x.y / D + 1)^3.

    Args:
        a: shape (m, D); b: shape (n, D).
    """
    d = a.shape[1]
    k_aa = (a @ a.T / d + 1.0) ** 3
    k_bb = (b @ b.T / d + 1.0) ** 3
    k_ab = (a @ b.T / d + 1.0) ** 3
    m, n = len(a), len(b)
    term_a = (k_aa.sum() - np.trace(k_aa)) / (m * (m - 1))
    term_b = (k_bb.sum() - np.trace(k_bb)) / (n * (n - 1))
    return float(term_a + term_b - 2.0 * k_ab.mean())


@register_metric
def kid(
    features_a: np.ndarray,
    features_b: np.ndarray,
    num_subsets: int = 100,
    max_subset_size: int = 1000,
    seed: int = 0,
) -> dict:
    """Kernel Inception Distance (Bińkowski et al. 2018) with its standard error.

    Unbiased MMD^2 with a cubic polynomial kernel, averaged over random subsets (as in
    stylegan2-ada). Per-chart features (N, K, D) give the mean over charts of the per-chart
    KID, computed on the same subsets, so the standard error covers the chart average.

    Args:
        features_a: shape (N_a, D) or (N_a, K, D).
        features_b: same layout as ``features_a``.
        num_subsets: random subsets drawn (each of both sets).
        max_subset_size: subset size cap; the size is min(N_a, N_b, cap).
        seed: seeds the subset draws.

    Returns:
        ``{"kid": mean, "kid_se": std / sqrt(num_subsets), "kid_std": std over subsets,
        "subset_size", "num_subsets"}``. With subsets as large as the sets, every draw is
        the same estimate and the standard error is 0 (small sets: read it with care).
    """
    a = np.asarray(features_a, dtype=np.float64)
    b = np.asarray(features_b, dtype=np.float64)
    if a.ndim == 2:
        a, b = a[:, None], b[:, None]
    a = _check_features(a, "features_a", 3)
    b = _check_features(b, "features_b", 3)
    if a.shape[1:] != b.shape[1:]:
        raise EvaluationError(f"feature shapes differ: {a.shape} vs {b.shape}")
    if num_subsets < 1:
        raise EvaluationError(f"num_subsets must be >= 1, got {num_subsets}")
    m = min(len(a), len(b), max_subset_size)
    rng = np.random.default_rng(seed)
    estimates = np.empty(num_subsets)
    for s in range(num_subsets):
        ia = rng.choice(len(a), m, replace=False)
        ib = rng.choice(len(b), m, replace=False)
        estimates[s] = np.mean([_polynomial_mmd2(a[ia, k], b[ib, k]) for k in range(a.shape[1])])
    std = float(estimates.std(ddof=1)) if num_subsets > 1 else 0.0
    return {"kid": float(estimates.mean()), "kid_se": std / np.sqrt(num_subsets),
            "kid_std": std, "subset_size": int(m), "num_subsets": int(num_subsets)}  # fmt: skip
