"""Where a basis generator starts: the fixed map its latent skip adds to the MLP's output.

With ``latent_skip``, G's leading m whitened coefficients are
``start(z, r) + MLP(z, r)``, so before any training G already samples a distribution fitted to
the real coefficients and the GAN learns the correction. The starts:

- ``gaussian``: ``start(z) = z[:, :m]``, the Gaussian with the data's mean and covariance
  along the principal directions. anny's meshes come from bounded, often two-humped
  phenotype distributions, so the Gaussian's tails leave the data: on anny-face with age,
  gender and fat, its samples sit 8.7x as far from the nearest real face as held-out faces do.
- ``marginals``: each coefficient through the real data's own quantile function,
  ``start(z)_k = Q_k(Phi(z_k))`` (piecewise linear between ``levels`` quantiles): smooth in z,
  bounded by the data's range, the data's marginal shapes (anny-face: 2.5x).
- ``conditional:N``: a Gaussian mixture of N full-covariance components (scikit-learn's EM)
  fitted to the coefficients and the attributes' real scores s (their linear scorer's,
  standardised) together, drawn from exactly at the scores S(u), S the training scores'
  quantile function at ``u = (r + 1) / 2`` (clipped to [0.02, 0.98], as the quantile loss
  clips it; 129 levels, each a real mesh's score, so r = 0 starts at the median mesh and a
  two-humped score jumps across its gap): the component by its posterior given S(u) (the
  spare latent ``z[:, m]`` picks it through Phi), then the component's conditional Gaussian
  of the coefficients given S(u). Its draws follow the data's clusters and move between them
  as r does, so G starts with the slider the quantile loss asks for.

The fitted numbers are buffers, so they travel in G's state dict.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn

START_KINDS = ("gaussian", "marginals", "conditional")
MARGINAL_LEVELS = 129
"""Quantiles per coefficient of the ``marginals`` start (about 20 training meshes a bin for
the lite body)."""
QUANTILE_CLIP = (0.02, 0.98)
"""The real quantiles r = -1 / +1 stand for in the ``conditional`` start and the quantile
loss."""


def parse_start(text: str) -> tuple[str, int]:
    """``"gaussian"`` / ``"marginals"`` / ``"conditional:N"`` -> (kind, N or 0): N mixture
    components of the coefficients and scores together.

    Raises:
        ValueError: anything else.
    """
    kind, sep, count = text.partition(":")
    if kind not in START_KINDS or bool(sep) != (kind == "conditional"):
        raise ValueError(f"latent_start must be gaussian, marginals or conditional:N, got {text!r}")
    if not sep:
        return kind, 0
    try:
        n = int(count)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"latent_start {kind}:N needs a whole N >= 1, got {text!r}")
    return kind, n


def spare_latents(text: str) -> int:
    """Latent entries the start needs beyond the m it maps (1 for the mixture's selector)."""
    return 1 if parse_start(text)[1] > 0 else 0


def _phi(z: Tensor) -> Tensor:
    """Standard normal CDF, kept inside (0, 1)."""
    return (0.5 * (1.0 + torch.erf(z / math.sqrt(2.0)))).clamp(1e-7, 1 - 1e-7)


def marginal_map(z: Tensor, quantiles: Tensor) -> Tensor:
    """Each column of z through its quantile function.

    Args:
        z: (B, m) standard normal entries.
        quantiles: (L, m), column k the values of coefficient k at levels 0, 1/(L-1), ..., 1.

    Returns:
        (B, m): ``Q_k(Phi(z_k))``, linear between levels (differentiable in z).
    """
    return quantile_map(_phi(z), quantiles)


def quantile_map(u: Tensor, quantiles: Tensor) -> Tensor:
    """Each column of u (in [0, 1]) through its quantile function, (B, m) -> (B, m); the
    quantiles (L, m) are at levels 0, 1/(L-1), ..., 1, linear between them."""
    levels = quantiles.shape[0]
    x = u.clamp(0, 1) * (levels - 1)
    i = x.floor().long().clamp(0, levels - 2)
    w = x - i
    low = torch.gather(quantiles, 0, i)
    high = torch.gather(quantiles, 0, i + 1)
    return low + w * (high - low)


class LatentStart(nn.Module):
    """The start map z (B, latent_dim) -> (B, m); its fitted numbers are buffers.

    Args:
        kind: ``gaussian``, ``marginals`` or ``conditional:N``.
        size: m, the coefficients it starts.
        attributes: A, the columns of r (``conditional``).
    """

    def __init__(self, kind: str, size: int, attributes: int = 0):
        super().__init__()
        self.kind, self.components = parse_start(kind)
        self.size = size
        self.attributes = attributes
        n, a = self.components, attributes
        if self.kind == "marginals":
            levels = torch.linspace(0, 1, MARGINAL_LEVELS)[:, None]
            # Until fitted (or loaded): the standard normal's own quantiles, i.e. ~identity.
            normal = torch.special.ndtri(levels.clamp(1e-3, 1 - 1e-3)).expand(-1, size)
            self.register_buffer("quantiles", normal.contiguous().clone())
        if self.kind == "conditional":
            # The standardised real scores' quantiles, (A, levels); until fitted a line.
            ramp = torch.linspace(-1.7, 1.7, MARGINAL_LEVELS)
            self.register_buffer("score_levels", ramp.repeat(a, 1))
            self.register_buffer("cumulative", torch.arange(1, n + 1, dtype=torch.float32) / n)
            self.register_buffer("means", torch.zeros(n, size))
            self.register_buffer("cholesky", torch.eye(size).repeat(n, 1, 1))
            # Per component: the scores' mean, precision and log-determinant (the posterior
            # given the scores) and the gain of the coefficients' conditional mean on them.
            self.register_buffer("score_means", torch.zeros(n, a))
            self.register_buffer("score_precision", torch.eye(a).repeat(n, 1, 1))
            self.register_buffer("score_logdet", torch.zeros(n))
            self.register_buffer("gain", torch.zeros(n, a, size))

    def forward(self, z: Tensor, r: Tensor | None = None) -> Tensor:
        """z (B, latent_dim), r (B, A) -> (B, m); the conditional start also reads
        ``z[:, m]`` and r (None: every attribute at its median, r = 0)."""
        m = self.size
        if self.kind == "marginals":
            return marginal_map(z[:, :m], self.quantiles)
        if self.kind == "conditional":
            return self._conditional_mixture(z, self.scores_at(r, len(z)))
        return z[:, :m]

    def scores_at(self, r: Tensor | None, batch: int) -> Tensor:
        """The conditional start's standardised real scores at r (B, A) -> (B, A): the
        training scores' quantile function at ``(r + 1) / 2``, clipped to
        ``QUANTILE_CLIP`` (None: the median, r = 0)."""
        levels = self.score_levels
        if r is None:
            r = torch.zeros(batch, self.attributes, device=levels.device, dtype=levels.dtype)
        u = ((r + 1) / 2).clamp(*QUANTILE_CLIP)
        if not self.attributes:
            return u
        return quantile_map(u, levels.T)

    def component_posterior(self, scores: Tensor) -> Tensor:
        """``conditional:N``: each component's probability given the scores, (B, A) ->
        (B, N)."""
        d = scores[:, None, :] - self.score_means  # (B, N, A)
        maha = torch.einsum("bna,nac,bnc->bn", d, self.score_precision, d)
        prior = torch.log(torch.diff(self.cumulative, prepend=self.cumulative.new_zeros(1)))
        return torch.softmax(prior - 0.5 * (self.score_logdet + maha), dim=1)

    def _conditional_mixture(self, z: Tensor, scores: Tensor) -> Tensor:
        """Draws of the coefficients given the scores (B, A) -> (B, m)."""
        m = self.size
        cumulative = self.component_posterior(scores).cumsum(1)  # (B, N)
        cumulative[:, -1] = 1.0
        u = _phi(z[:, m]).contiguous()[:, None]
        j = torch.searchsorted(cumulative.contiguous(), u)[:, 0].clamp(max=self.components - 1)
        d = scores - self.score_means[j]  # (B, A)
        mean = self.means[j] + torch.einsum("ba,bam->bm", d, self.gain[j])
        return mean + torch.einsum("bij,bj->bi", self.cholesky[j], z[:, :m])

    @torch.no_grad()
    def fit(self, values: Tensor, seed: int = 0, scores: Tensor | None = None) -> LatentStart:
        """Fit to the real coefficients of the training meshes.

        Args:
            values: (N, m) whitened coefficients.
            seed: the mixture's initialisation.
            scores: (N, A) the meshes' attribute scores, on any linear scale (the run's
                real-data scorer's; ``conditional``, required there when A > 0).

        Returns:
            self.

        Raises:
            ValueError: wrong width, or fewer meshes than the start needs.
        """
        if values.ndim != 2 or values.shape[1] != self.size:
            raise ValueError(f"start of {self.size} coefficients got values {tuple(values.shape)}")
        x = values.detach().double().cpu()
        if self.kind == "marginals":
            if len(x) < 2:
                raise ValueError("the marginals start needs at least 2 training meshes")
            levels = torch.linspace(0, 1, MARGINAL_LEVELS, dtype=torch.float64)
            self.quantiles.copy_(torch.quantile(x, levels, dim=0).float())
        if self.kind != "conditional":
            return self
        s = torch.zeros(len(x), self.attributes, dtype=torch.float64)
        if self.attributes:
            if scores is None or tuple(scores.shape) != (len(x), self.attributes):
                raise ValueError(
                    f"the conditional start needs ({len(x)}, {self.attributes}) attribute "
                    f"scores, got {None if scores is None else tuple(scores.shape)}"
                )
            s = scores.detach().double().cpu()
            s = (s - s.mean(0)) / s.std(0).clamp_min(1e-12)
            levels = torch.linspace(0, 1, MARGINAL_LEVELS, dtype=torch.float64)
            # Each level a real mesh's score (the nearest rank): with two humps, the median
            # by interpolation is the middle of the gap, a score no mesh has, and r = 0
            # would start G there (anny-face's gender, age and fat).
            nearest = torch.quantile(s, levels, dim=0, interpolation="nearest")
            self.score_levels.copy_(nearest.T.float())
        return self._fit_conditional_mixture(x, s, seed)

    def _store_mixture(self, weights, means, covariances) -> np.ndarray:
        """Store components (heaviest first) as cumulative weights, means and Cholesky
        factors; returns the order."""
        order = np.argsort(-weights)
        w = torch.as_tensor(weights[order])
        self.cumulative.copy_((w.cumsum(0) / w.sum()).float())
        self.cumulative[-1] = 1.0
        self.means.copy_(torch.as_tensor(means[order]).float())
        self.cholesky.copy_(torch.linalg.cholesky(torch.as_tensor(covariances[order])).float())
        return order

    def _fit_conditional_mixture(self, x: Tensor, s: Tensor, seed: int) -> LatentStart:
        """``conditional:N``: a mixture on (coefficients, scores) (N, m + A), split into the
        scores' marginal and the coefficients' conditional per component."""
        m = self.size
        gm = _mixture(torch.cat((x, s), 1), self.components, seed)
        cov = torch.as_tensor(gm.covariances_)  # (N, m + A, m + A)
        c_cc, c_cs, c_ss = cov[:, :m, :m], cov[:, :m, m:], cov[:, m:, m:]
        precision = torch.linalg.inv(c_ss)  # (N, A, A)
        gain = precision @ c_cs.transpose(1, 2)  # (N, A, m)
        rest = c_cc - c_cs @ gain  # (N, m, m), the conditional covariance
        rest = 0.5 * (rest + rest.transpose(1, 2))
        order = self._store_mixture(gm.weights_, gm.means_[:, :m], rest.numpy())
        self.score_means.copy_(torch.as_tensor(gm.means_[order, m:]).float())
        self.score_precision.copy_(precision[order].float())
        self.score_logdet.copy_(torch.linalg.slogdet(c_ss[order]).logabsdet.float())
        self.gain.copy_(gain[order].float())
        return self


def _mixture(x: Tensor, components: int, seed: int):
    """scikit-learn's full-covariance Gaussian mixture fitted to x (N, d).

    Raises:
        ValueError: fewer than 2 meshes a component.
    """
    from sklearn.mixture import GaussianMixture

    if len(x) < 2 * components:
        raise ValueError(
            f"a mixture of {components} components needs at least {2 * components} training "
            f"meshes, got {len(x)}"
        )
    gm = GaussianMixture(components, covariance_type="full", random_state=seed, reg_covar=1e-4)
    return gm.fit(x.numpy())
