"""Attribute estimators independent of the critic (docs/evaluation.md).

* :class:`RidgeEstimator`: ridge regression from template-aligned vertices (flattened) to
  known attributes, the penalty picked per attribute by exact leave-one-out error (the SVD
  form of generalised cross-validation). Fit it on real meshes passed through the same
  chart -> mesh pipeline as generated ones: a linear estimator extrapolates wildly off the data
  manifold (measured), so it must at least see the pipeline's own smoothing.
* Geometric measures that need no fit: height (extent along the up axis), enclosed volume
  (divergence theorem) and volume / height^3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rank3dgan.evaluation.registry import EvaluationError

DEFAULT_ALPHAS = tuple(10.0 ** np.arange(-6, 4))
"""Ridge penalties tried, relative to the mean squared singular value of the centred data."""


@dataclass(frozen=True)
class RidgeEstimator:
    """A fitted ridge regression ``y = (x - x_mean) @ coef + y_mean`` per attribute."""

    names: tuple[str, ...]
    """Attribute names, the columns of the prediction."""
    x_mean: np.ndarray
    """(3V,) mean of the training features."""
    coef: np.ndarray
    """(3V, A) coefficients."""
    y_mean: np.ndarray
    """(A,) mean of the training targets."""
    alphas: np.ndarray
    """(A,) chosen absolute penalty per attribute."""
    loo_rmse: np.ndarray
    """(A,) leave-one-out RMSE on the training meshes at the chosen penalty."""

    @classmethod
    def fit(
        cls,
        verts: np.ndarray,
        targets: np.ndarray,
        names: tuple[str, ...] | list[str],
        alphas: tuple[float, ...] = DEFAULT_ALPHAS,
    ) -> RidgeEstimator:
        """Fit on meshes in correspondence.

        Args:
            verts: shape (N, V, 3), metres.
            targets: shape (N, A), finite.
            names: A attribute names.
            alphas: relative penalties to choose from (times the mean squared singular value).

        Returns:
            The estimator.
        """
        x = np.asarray(verts, dtype=np.float64).reshape(len(verts), -1)  # (N, 3V)
        y = np.asarray(targets, dtype=np.float64).reshape(len(x), -1)  # (N, A)
        if len(x) < 3 or y.shape[1] != len(names):
            raise EvaluationError(
                f"ridge fit needs >= 3 meshes and one target column per name; got {x.shape}, "
                f"{y.shape}, {len(names)} names"
            )
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            raise EvaluationError("ridge fit: vertices or targets contain NaN or inf")
        x_mean, y_mean = x.mean(0), y.mean(0)
        u, s, vt = np.linalg.svd(x - x_mean, full_matrices=False)  # (N, r), (r,), (r, 3V)
        uty = u.T @ (y - y_mean)  # (r, A)
        scale = np.mean(s**2)
        best = np.full(y.shape[1], np.inf)
        chosen = np.zeros(y.shape[1])
        for alpha in np.asarray(alphas, dtype=np.float64) * scale:
            shrink = s**2 / (s**2 + alpha)  # (r,)
            fitted = u @ (shrink[:, None] * uty) + y_mean  # (N, A)
            # Leave-one-out residual of a linear smoother: (y - y_hat) / (1 - H_ii); the
            # centring adds 1/N to every H_ii.
            h = (u**2) @ shrink + 1.0 / len(x)  # (N,)
            loo = ((y - fitted) / (1.0 - h)[:, None]) ** 2  # (N, A)
            rmse = np.sqrt(loo.mean(0))
            better = rmse < best
            best[better], chosen[better] = rmse[better], alpha
        coef = vt.T @ ((s[:, None] / (s[:, None] ** 2 + chosen[None])) * uty)  # (3V, A)
        return cls(tuple(names), x_mean, coef, y_mean, chosen, best)

    def predict(self, verts: np.ndarray) -> np.ndarray:
        """Estimated attributes of meshes (N, V, 3) -> (N, A)."""
        x = np.asarray(verts, dtype=np.float64).reshape(len(verts), -1)
        if x.shape[1] != len(self.x_mean):
            raise EvaluationError(
                f"meshes have {x.shape[1] // 3} vertices, the estimator {len(self.x_mean) // 3}"
            )
        return (x - self.x_mean) @ self.coef + self.y_mean


def mesh_height(verts: np.ndarray, up_axis: int = 2) -> np.ndarray:
    """Extent along the up axis: (N, V, 3) -> (N,) in the input unit."""
    v = np.asarray(verts, dtype=np.float64)
    return v[..., up_axis].max(-1) - v[..., up_axis].min(-1)


def mesh_volume(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Enclosed volume by the divergence theorem, sum_f p0 . (p1 x p2) / 6.

    Exact for closed meshes; the absolute value makes it independent of the orientation.

    Args:
        verts: shape (N, V, 3) (or (V, 3)).
        faces: shape (F, 3).

    Returns:
        Volumes, shape (N,) (or a 0-d array), in the input unit cubed.
    """
    v = np.asarray(verts, dtype=np.float64)
    f = np.asarray(faces)
    p0, p1, p2 = v[..., f[:, 0], :], v[..., f[:, 1], :], v[..., f[:, 2], :]
    return np.abs(np.einsum("...fi,...fi->...", p0, np.cross(p1, p2)) / 6.0)


def geometric_measures(
    verts: np.ndarray, faces: np.ndarray, closed: bool = True, up_axis: int = 2
) -> dict[str, np.ndarray]:
    """Height (m), and for closed meshes volume (litres) and volume / height^3.

    Args:
        verts: shape (N, V, 3), metres.
        faces: shape (F, 3).
        closed: whether the surface is closed (volume is meaningless otherwise).
        up_axis: index of the up axis (anny: 2, Z up).

    Returns:
        name -> (N,) values.
    """
    height = mesh_height(verts, up_axis)
    out = {"height": height}
    if closed:
        volume = mesh_volume(verts, faces)  # m^3
        out["volume"] = volume * 1000.0  # litres
        out["volume_per_height3"] = volume / np.maximum(height, 1e-12) ** 3
    return out


GEOMETRIC_PROXY = {"weight": "volume", "height": "height"}
"""The geometric measure that should follow an attribute, where one exists."""
