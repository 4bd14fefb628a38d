"""The Gaussian-mixture anchor: a mixture on the PCA coefficients, with the linear slider.

l-GAN (Achlioptas et al. 2018) found that a Gaussian mixture on autoencoder codes beat its
GANs; on meshes in correspondence the PCA coefficients play the codes' part. The training
meshes' whitened coefficients c (k,) are fitted by scikit-learn's ``GaussianMixture`` (full
covariances); the rankers and slider directions are the linear baseline's
(:mod:`rank3dgan.baselines.linear`).

G(z, r) is a deterministic function of z, so a seed means the same mesh everywhere: z has
k + 1 entries; Phi(z_0) picks the component by its cumulative weight, and the code is
``mean_m + L_m z_1:`` (L_m the Cholesky factor of component m's covariance). The code then
moves along the slider directions until each score sits at the real scores' quantile
(r + 1) / 2, as in the linear baseline, so r drawn uniformly gives the data's own spread of
each ranked score.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from rank3dgan.baselines.common import BaselineError, score_levels
from rank3dgan.baselines.linear import LinearConfig, LinearSlider, train_linear


@dataclass(frozen=True)
class GMMConfig:
    """Settings of the Gaussian-mixture baseline."""

    mixture_components: int = 10
    """Components of the mixture (10, full covariance, in the diversity trial)."""
    variance: float = 0.999999
    """Explained variance that sets k, the PCA coefficients the mixture models."""
    max_components: int = 64
    """Upper bound on k."""
    covariance: str = "full"
    """scikit-learn covariance type: "full" or "diag"."""
    l2: float = 1e-2
    """Ridge penalty of the logistic ranker, on whitened coefficients."""
    orthogonal: bool = False
    """Make each slider direction orthogonal to the other attributes' rankers."""
    seed: int = 0
    """Seeds the mixture's initialisation."""


PRESETS = {"gmm": GMMConfig(), "gmm-orthogonal": GMMConfig(orthogonal=True)}
"""Named settings (``baseline train --kind gmm --preset NAME``)."""


def fit_mixture(codes: np.ndarray, config: GMMConfig) -> dict[str, np.ndarray]:
    """A Gaussian mixture of codes (N, k): weights (M,), means (M, k), Cholesky factors
    (M, k, k) of the covariances (lower triangular)."""
    try:
        from sklearn.mixture import GaussianMixture
    except ImportError:  # pragma: no cover - a declared dependency
        raise BaselineError(
            "the gmm baseline needs scikit-learn: pip install scikit-learn"
        ) from None
    if config.covariance not in ("full", "diag"):
        raise BaselineError(f"covariance must be 'full' or 'diag', got {config.covariance!r}")
    m = config.mixture_components
    if not 1 <= m <= len(codes):
        raise BaselineError(f"mixture_components must be in [1, {len(codes)}], got {m}")
    gmm = GaussianMixture(m, covariance_type=config.covariance, random_state=config.seed)
    gmm.fit(codes)
    cov = (
        gmm.covariances_
        if config.covariance == "full"
        else np.stack([np.diag(c) for c in gmm.covariances_])
    )  # fmt: skip  (M, k, k)
    return {
        "weights": gmm.weights_,
        "means": gmm.means_,
        "chol": np.linalg.cholesky(cov + 1e-9 * np.eye(cov.shape[1])),
    }


def train_gmm(dataset: Any, config: GMMConfig) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Fit the mixture baseline on a dataset's training meshes and pairs.

    Returns:
        The checkpoint state (the linear baseline's tensors plus the mixture's) and the record.
    """
    start = time.perf_counter()
    linear = LinearConfig(config.variance, config.max_components, config.l2, config.orthogonal)
    state, record = train_linear(dataset, linear)
    train = np.flatnonzero(dataset.mesh_split == 0)
    x = np.asarray(dataset.verts[train], dtype=np.float64).reshape(len(train), -1)
    mean, basis, std = (state[k].double().numpy() for k in ("mean", "basis", "std"))
    codes = (x - mean) @ basis.T / std  # (N_train, k)
    mixture = fit_mixture(codes, config)
    state.update({f"mixture_{k}": torch.from_numpy(v).float() for k, v in mixture.items()})
    record.update(
        mixture_components=int(config.mixture_components),
        fit_seconds=time.perf_counter() - start,
    )
    return state, record


class MixtureSlider(LinearSlider):
    """A loaded mixture baseline: z (B, k + 1) -> a mixture code -> the linear slider.

    Meshes share the template's faces, so it generates, edits, transfers and views as the
    linear baseline does.
    """

    kind = "gmm"

    def __init__(
        self,
        state: dict[str, Tensor],
        attribute_names: tuple[str, ...],
        config: dict[str, Any],
        record: dict[str, Any],
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(state, attribute_names, config, record, device)
        self.weights = state["mixture_weights"].to(self.device)  # (M,)
        self.means = state["mixture_means"].to(self.device)  # (M, k)
        self.chol = state["mixture_chol"].to(self.device)  # (M, k, k)
        self.bounds = torch.cat((torch.zeros(1, device=self.device), self.weights.cumsum(0)))
        self.bounds[-1] = 1.0
        self.latent_dim = int(self.means.shape[1]) + 1

    def mixture_codes(self, z: Tensor) -> Tensor:
        """z (B, k + 1) -> (B, k) codes drawn from the mixture (deterministic in z)."""
        z = torch.as_tensor(z, dtype=torch.float32, device=self.device)
        u = 0.5 * (1 + torch.erf(z[:, 0] / math.sqrt(2)))  # Phi(z_0), (B,)
        comp = (torch.searchsorted(self.bounds, u.contiguous(), right=True) - 1).clamp(
            0, len(self.weights) - 1
        )
        return self.means[comp] + torch.einsum("bij,bj->bi", self.chol[comp], z[:, 1:])

    def codes(self, z: Tensor, r: Tensor | float | None = None) -> Tensor:
        """(B, k) whitened coefficients of G(z, r)."""
        return super().codes(self.mixture_codes(z), r)

    @torch.no_grad()
    def encode(self, verts: Tensor, refine_steps: int | None = None) -> tuple[Tensor, Tensor]:
        """(z, r) with G(z, r) = the mesh's projection on the PCA span, exactly: the mesh's
        code goes to its most responsible component m, z_0 to the middle of m's interval and
        z_1: = L_m^{-1} (c - mean_m); r is its scores' level among the real ones."""
        del refine_steps
        c = self.coefficients(verts)  # (B, k)
        diff = c[:, None] - self.means[None]  # (B, M, k)
        white = torch.linalg.solve_triangular(
            self.chol[None].expand(len(c), -1, -1, -1), diff[..., None], upper=False
        )[..., 0]  # (B, M, k)
        logdet = torch.log(torch.diagonal(self.chol, dim1=1, dim2=2)).sum(1)  # (M,)
        loglik = torch.log(self.weights) - logdet - 0.5 * white.square().sum(-1)  # (B, M)
        comp = loglik.argmax(1)
        mid = (0.5 * (self.bounds[comp] + self.bounds[comp + 1])).clamp(1e-6, 1 - 1e-6)
        z0 = math.sqrt(2) * torch.erfinv(2 * mid - 1)
        z = torch.cat((z0[:, None], white[torch.arange(len(c)), comp]), dim=1)
        r = score_levels(self.real_scores, c @ self.rankers.T) * 2 - 1
        return z, r


def gmm_config(values: dict[str, Any]) -> GMMConfig:
    """A GMMConfig from a dict, refusing unknown fields."""
    known = set(asdict(GMMConfig()))
    unknown = sorted(set(values) - known)
    if unknown:
        raise BaselineError(f"unknown gmm setting(s) {', '.join(unknown)}; known: {sorted(known)}")
    return GMMConfig(**values)
