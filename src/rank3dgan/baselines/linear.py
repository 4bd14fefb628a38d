"""The linear anchor: PCA of the training meshes and a logistic ranker on coefficient
differences, the baseline a practical user tries first.

The meshes' vertices (N, V, 3) are flattened to x (N, 3V). PCA keeps the fewest k components
whose explained variance reaches ``variance``; a mesh's code is its whitened coefficient vector
c = B (x - mean) / s (k,), so training codes are ~N(0, I). Per attribute a, a logistic ranker
w_a (k,) is fitted on the training pairs: P(i has more a than j) = sigmoid(w_a . (c_i - c_j)).

G(z, r): z ~ N(0, I_k) is a code; it moves along the slider directions D (A, k) until every
score w_a . c sits at the real training scores' quantile (r_a + 1) / 2:

    c = z + alpha D,   (W D^T) alpha = t(r) - W z.

With ``orthogonal`` each direction is w_a minus its projection on the other attributes'
rankers (InterFaceGAN's conditional manipulation): moving one slider leaves the other scores
where they are. Without it D = W (for one attribute both are w_a's own direction).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from rank3dgan.baselines.common import (
    BaselineError,
    BaselineModel,
    real_score_quantiles,
    score_levels,
    training_pairs,
)


@dataclass(frozen=True)
class LinearConfig:
    """Settings of the linear baseline."""

    variance: float = 0.999
    """Explained variance that sets k (the fewest components reaching it)."""
    max_components: int = 256
    """Upper bound on k."""
    l2: float = 1e-2
    """Ridge penalty of the logistic ranker, on whitened coefficients."""
    orthogonal: bool = False
    """Make each slider direction orthogonal to the other attributes' rankers."""
    newton_steps: int = 50
    """Newton iterations of the ranker fit (it converges in ~10)."""


PRESETS = {"linear": LinearConfig(), "linear-orthogonal": LinearConfig(orthogonal=True)}
"""Named settings (``baseline train --kind linear --preset NAME``)."""


def fit_pca(
    x: np.ndarray, variance: float, max_components: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """PCA of the rows of x with k chosen by explained variance.

    Args:
        x: (N, D) samples.
        variance: explained-variance fraction in (0, 1].
        max_components: upper bound on k.

    Returns:
        mean (D,), basis (k, D) orthonormal rows, std (k,) the components' standard deviations,
        explained (k,) cumulative explained-variance fractions.
    """
    if not 0.0 < variance <= 1.0:
        raise BaselineError(f"variance must be in (0, 1], got {variance}")
    x = np.asarray(x, dtype=np.float64)
    mean = x.mean(axis=0)
    c = torch.from_numpy(x - mean)
    # A randomised SVD of the leading components (seeded: the same answer every time) costs
    # a tenth of a full SVD or eigendecomposition at N ~ D ~ 3000; the total variance, which
    # sets the explained fraction, is exact.
    total_all = float((c**2).sum()) / max(len(x) - 1, 1)
    q = min(32, max_components + 8, *c.shape)
    while True:  # widen until the leading q reach the variance (or the bound)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            _, sing, v = torch.svd_lowrank(c, q=q, niter=4)
        var = sing.numpy() ** 2 / max(len(x) - 1, 1)
        widest = min(max_components + 8, *c.shape)
        if var[:-4].sum() >= variance * total_all or q >= widest:
            break
        q = min(2 * q, widest)
    vt = v.T.numpy()
    total = total_all
    if not total > 0:
        raise BaselineError("the training meshes are all identical: nothing to learn")
    cumulative = np.cumsum(var) / total
    spanned = int((var > total * 1e-12).sum())
    k = int(np.searchsorted(cumulative, variance - 1e-12) + 1)
    k = max(1, min(k, max_components, spanned))
    return mean, vt[:k].copy(), np.sqrt(var[:k]), cumulative[:k]


def fit_logistic_ranker(diffs: np.ndarray, labels: np.ndarray, l2: float, steps: int) -> np.ndarray:
    """Newton's method for the ranker w minimising the mean logistic loss + l2/2 |w|^2.

    Args:
        diffs: (P, k) code differences c_i - c_j.
        labels: (P,) 1 when i has more, 0 when less.
        l2: ridge weight (> 0 keeps the problem strictly convex on separable pairs).
        steps: iterations.

    Returns:
        w (k,).
    """
    d = np.asarray(diffs, dtype=np.float64)
    y = np.asarray(labels, dtype=np.float64)
    w = np.zeros(d.shape[1])
    for _ in range(steps):
        p = 1.0 / (1.0 + np.exp(-(d @ w)))
        grad = d.T @ (p - y) / len(d) + l2 * w
        hess = (d * (p * (1 - p))[:, None]).T @ d / len(d) + l2 * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w


def slider_directions(rankers: np.ndarray, orthogonal: bool) -> np.ndarray:
    """(A, k) rankers -> (A, k) directions the codes move along (see the module docstring)."""
    w = np.asarray(rankers, dtype=np.float64)
    if not orthogonal or len(w) == 1:
        return w.copy()
    out = np.empty_like(w)
    for a in range(len(w)):
        others = np.delete(w, a, axis=0)  # (A-1, k)
        q, _ = np.linalg.qr(others.T)  # (k, A-1) orthonormal basis of their span
        out[a] = w[a] - q @ (q.T @ w[a])
    return out


def place_codes(codes: Tensor, rankers: Tensor, directions: Tensor, targets: Tensor) -> Tensor:
    """Move codes along the directions until their scores equal the targets.

    Args:
        codes: (B, k).
        rankers: W (A, k).
        directions: D (A, k).
        targets: (B, A) scores to reach.

    Returns:
        (B, k) codes c with c W^T = targets.
    """
    gram = rankers @ directions.T  # (A, A)
    alpha = torch.linalg.solve(gram, (targets - codes @ rankers.T).T).T  # (B, A)
    return codes + alpha @ directions


def train_linear(dataset: Any, config: LinearConfig) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Fit the linear baseline on a dataset's training meshes and pairs.

    Returns:
        The checkpoint state (tensors) and the record (k, explained variance, held-out pair
        accuracy per attribute, fit seconds).
    """
    start = time.perf_counter()
    train = np.flatnonzero(dataset.mesh_split == 0)
    x = np.asarray(dataset.verts[train], dtype=np.float64).reshape(len(train), -1)
    mean, basis, std, explained = fit_pca(x, config.variance, config.max_components)
    codes_all = _codes(np.asarray(dataset.verts, dtype=np.float64), mean, basis, std)  # (N, k)
    i, j, labels = training_pairs(dataset, split=0)
    rankers = []
    for a, name in enumerate(dataset.attribute_names):
        used = labels[:, a] != -1
        if not used.any():
            raise BaselineError(f"{dataset.path}: no training pair compares {name!r}")
        d = codes_all[i[used]] - codes_all[j[used]]
        rankers.append(fit_logistic_ranker(d, labels[used, a], config.l2, config.newton_steps))
    w = np.stack(rankers)  # (A, k)
    directions = slider_directions(w, config.orthogonal)
    scores = codes_all[train] @ w.T  # (N_train, A)
    record = {
        "components": int(len(std)),
        "explained_variance": float(explained[-1]),
        "fit_seconds": time.perf_counter() - start,
        "holdout_pair_accuracy": _holdout_accuracy(dataset, codes_all, w),
    }
    state = {
        "mean": torch.from_numpy(mean).float(),
        "basis": torch.from_numpy(basis).float(),
        "std": torch.from_numpy(std).float(),
        "rankers": torch.from_numpy(w).float(),
        "directions": torch.from_numpy(directions).float(),
        "real_scores": torch.from_numpy(scores).float(),
        "faces": torch.from_numpy(np.asarray(dataset.faces, dtype=np.int64)),
        "template_verts": torch.from_numpy(np.asarray(dataset.template_verts)).float(),
    }
    return state, record


def _codes(verts: np.ndarray, mean: np.ndarray, basis: np.ndarray, std: np.ndarray) -> np.ndarray:
    """(N, V, 3) -> (N, k) whitened coefficients."""
    x = verts.reshape(len(verts), -1)
    return (x - mean) @ basis.T / std


def _holdout_accuracy(dataset: Any, codes: np.ndarray, w: np.ndarray) -> dict[str, float]:
    """Accuracy of the rankers on the held-out pairs, per attribute (NaN without any)."""
    try:
        i, j, labels = training_pairs(dataset, split=1)
    except BaselineError:
        return {name: float("nan") for name in dataset.attribute_names}
    diff = (codes[i] - codes[j]) @ w.T  # (P, A)
    out = {}
    for a, name in enumerate(dataset.attribute_names):
        used = labels[:, a] != -1
        ok = ((diff[used, a] > 0) & (labels[used, a] == 1)) | (
            (diff[used, a] < 0) & (labels[used, a] == 0)
        )
        out[name] = float(ok.mean()) if used.any() else float("nan")
    return out


class LinearSlider(BaselineModel):
    """A loaded linear baseline: meshes on the template's faces, so it edits and transfers too.

    z is (B, k), r is (B, A) in [-1, 1], meshes are (B, V, 3) metres.
    """

    kind = "linear"
    fixed_topology = True

    def __init__(
        self,
        state: dict[str, Tensor],
        attribute_names: tuple[str, ...],
        config: dict[str, Any],
        record: dict[str, Any],
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(attribute_names, config, record, device)
        s = {k: v.to(self.device) for k, v in state.items()}
        self.mean, self.basis, self.std = s["mean"], s["basis"], s["std"]
        self.rankers, self.directions = s["rankers"], s["directions"]
        self.real_scores = s["real_scores"]
        self.faces = s["faces"].cpu().numpy()
        self.template_verts = s["template_verts"].double().cpu().numpy()
        self.latent_dim = int(self.basis.shape[0])
        self.step = 0
        self.refine_steps = 0

    def codes(self, z: Tensor, r: Tensor | float | None = None) -> Tensor:
        """(B, k) whitened coefficients of G(z, r)."""
        z = torch.as_tensor(z, dtype=torch.float32, device=self.device)
        levels = (self._r(z, r) + 1) / 2
        targets = real_score_quantiles(self.real_scores, levels)
        return place_codes(z, self.rankers, self.directions, targets)

    @torch.no_grad()
    def meshes(self, z: Tensor, r: Tensor | float | None = None) -> Tensor:
        """G(z, r) as (B, V, 3) vertices in metres."""
        c = self.codes(z, r)
        x = self.mean + (c * self.std) @ self.basis
        return x.reshape(len(c), -1, 3)

    def mesh_list(
        self, z: Tensor, r: Tensor | float | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(v, self.faces) for v in self.meshes(z, r).cpu().numpy()]

    @torch.no_grad()
    def coefficients(self, verts: Tensor) -> Tensor:
        """(B, V, 3) meshes in the template's correspondence -> (B, k) codes."""
        x = torch.as_tensor(verts, dtype=torch.float32, device=self.device)
        x = x.reshape(len(x), -1) if x.dim() == 3 else x.reshape(1, -1)
        return (x - self.mean) @ self.basis.T / self.std

    @torch.no_grad()
    def rank(self, verts: Tensor) -> Tensor:
        """(B, V, 3) -> (B, A) ranker scores."""
        return self.coefficients(verts) @ self.rankers.T

    @torch.no_grad()
    def encode(self, verts: Tensor, refine_steps: int | None = None) -> tuple[Tensor, Tensor]:
        """(z, r) of meshes: z is the mesh's own code (G(z, r) moves it by nothing), r the
        level of its scores among the real ones, mapped to [-1, 1]. ``refine_steps`` is
        accepted for the applications' sake; the answer is exact without refinement."""
        del refine_steps
        c = self.coefficients(verts)
        r = score_levels(self.real_scores, c @ self.rankers.T) * 2 - 1
        return c, r

    def reconstruct(self, verts: Tensor) -> Tensor:
        """G(E(x)): the mesh's projection on the PCA span, (B, V, 3)."""
        z, r = self.encode(verts)
        return self.meshes(z, r)


def linear_config(values: dict[str, Any]) -> LinearConfig:
    """A LinearConfig from a dict, refusing unknown fields."""
    known = set(asdict(LinearConfig()))
    unknown = sorted(set(values) - known)
    if unknown:
        raise BaselineError(
            f"unknown linear setting(s) {', '.join(unknown)}; known: {sorted(known)}"
        )
    return LinearConfig(**values)
