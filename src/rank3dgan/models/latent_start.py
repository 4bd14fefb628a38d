"""Where a basis generator starts: the fixed map its latent skip adds to the MLP's output.

With ``latent_skip``, G's leading m whitened coefficients (or decoder codes) are
``start(z, r) + MLP(z, r)``, so before any training G already samples a distribution fitted to
the real coefficients and the GAN learns the correction. The starts:

- ``gaussian``: ``start(z) = z[:, :m]``, the Gaussian with the data's mean and covariance
  along the principal directions. anny's meshes come from bounded, often two-humped
  phenotype distributions, so the Gaussian's tails leave the data: on anny-face with age,
  gender and fat, its samples sit 8.7x as far from the nearest real face as held-out faces do.
- ``marginals``: each coefficient through the real data's own quantile function,
  ``start(z)_k = Q_k(Phi(z_k))`` (piecewise linear between ``levels`` quantiles): smooth in z,
  bounded by the data's range, the data's marginal shapes (anny-face: 2.5x).
- ``conditional``: the real coefficients' least-squares line on the attributes' real scores
  s (their linear scorer's, standardised), plus each residual through its real quantile
  function: ``start(z, r) = a + S(u) B + Q_res(Phi(z))``, S the training scores' quantile
  function at ``u = (r + 1) / 2`` (clipped to [0.02, 0.98], as the quantile loss clips it;
  linear between 129 levels, each a real mesh's score, so r = 0 starts at the median mesh).
  The scorer is linear in the coefficients, so the start's score at r is exactly the real
  score at quantile u: G starts with the slider the quantile loss asks for, and where the
  real scores are two-humped (anny's gender, whose phenotype has no meshes between the
  humps) S jumps across the gap, so the line's middle is not a mesh nobody made. z only
  spreads the meshes around the line. Where the attributes move the mesh non-linearly the
  line is not enough (anny-face with age, gender and fat: its random draws sit 2.6x as far
  from the nearest real face as held-out faces do).
- ``conditional:N``: a Gaussian mixture of N full-covariance components fitted to the
  coefficients and the standardised scores together, drawn from exactly at the scores S(u):
  the component by its posterior given S(u) (the spare latent ``z[:, m]`` picks it through
  Phi), then the component's conditional Gaussian of the coefficients given S(u). Its
  draws follow the data's clusters and move between them as r does.
- ``mixture:N``: a Gaussian mixture of N full-covariance components (scikit-learn's EM) on
  the coefficients; the spare latent entry ``z[:, m]`` picks the component through Phi and
  ``z[:, :m]`` is the draw within it, ``mean_j + L_j z``. Smooth within a component,
  piecewise in ``z[:, m]`` (anny-face: 1.2x). A mixture's G must carry r across its
  clusters, which it does poorly where an attribute is what splits them.

The fitted numbers are buffers, so they travel in G's state dict.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn

START_KINDS = ("gaussian", "marginals", "conditional", "mixture")
MARGINAL_LEVELS = 129
"""Quantiles per coefficient of the ``marginals`` start (about 20 training meshes a bin for
the lite body)."""
QUANTILE_CLIP = (0.02, 0.98)
"""The real quantiles r = -1 / +1 stand for in the ``conditional`` start and the quantile
loss."""


def parse_start(text: str) -> tuple[str, int]:
    """``"gaussian"`` / ``"marginals"`` / ``"conditional[:N]"`` / ``"mixture:N"`` -> (kind,
    N or 0): N mixture components (for ``conditional``, of the coefficients and scores
    together; 0: the line and the residuals' marginals).

    Raises:
        ValueError: anything else.
    """
    kind, sep, count = text.partition(":")
    takes_count = kind in ("mixture", "conditional")
    if kind not in START_KINDS or (kind == "mixture" and not sep) or (sep and not takes_count):
        raise ValueError(
            "latent_start must be gaussian, marginals, conditional, conditional:N or "
            f"mixture:N, got {text!r}"
        )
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
    """Latent entries the start needs beyond the m it maps (1 for a mixture's selector)."""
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


def mixture_map(z: Tensor, selector: Tensor, cumulative: Tensor, means: Tensor,
                cholesky: Tensor) -> Tensor:  # fmt: skip
    """Gaussian-mixture draws from standard normal inputs.

    Args:
        z: (B, m) standard normal, the draw within the component.
        selector: (B,) standard normal; the component is the j with
            cumulative[j-1] <= Phi(selector) < cumulative[j].
        cumulative: (N,) cumulative component weights (the last is 1).
        means: (N, m).
        cholesky: (N, m, m) lower Cholesky factors of the component covariances.

    Returns:
        (B, m): ``means[j] + cholesky[j] @ z``.
    """
    j = torch.searchsorted(cumulative, _phi(selector).contiguous()).clamp(max=len(means) - 1)
    return means[j] + torch.einsum("bij,bj->bi", cholesky[j], z)


class LatentStart(nn.Module):
    """The start map z (B, latent_dim) -> (B, m); its fitted numbers are buffers.

    Args:
        kind: ``gaussian``, ``marginals``, ``conditional[:N]`` or ``mixture:N``.
        size: m, the coefficients (or codes) it starts.
        attributes: A, the columns of r (``conditional``).
    """

    def __init__(self, kind: str, size: int, attributes: int = 0):
        super().__init__()
        self.kind, self.components = parse_start(kind)
        self.size = size
        self.attributes = attributes
        n, a = self.components, attributes
        if self.kind == "conditional":
            # The standardised real scores' quantiles, (A, levels); until fitted a line.
            ramp = torch.linspace(-1.7, 1.7, MARGINAL_LEVELS)
            self.register_buffer("score_levels", ramp.repeat(a, 1))
        if self.kind == "conditional" and not n:
            self.register_buffer("intercept", torch.zeros(size))
            self.register_buffer("slope", torch.zeros(a, size))
        if self.kind == "marginals" or (self.kind == "conditional" and not n):
            levels = torch.linspace(0, 1, MARGINAL_LEVELS)[:, None]
            # Until fitted (or loaded): the standard normal's own quantiles, i.e. ~identity.
            normal = torch.special.ndtri(levels.clamp(1e-3, 1 - 1e-3)).expand(-1, size)
            self.register_buffer("quantiles", normal.contiguous().clone())
        elif n:
            self.register_buffer("cumulative", torch.arange(1, n + 1, dtype=torch.float32) / n)
            self.register_buffer("means", torch.zeros(n, size))
            self.register_buffer("cholesky", torch.eye(size).repeat(n, 1, 1))
        if self.kind == "conditional" and n:
            # Per component: the scores' mean, precision and log-determinant (the posterior
            # given the scores) and the gain of the coefficients' conditional mean on them.
            self.register_buffer("score_means", torch.zeros(n, a))
            self.register_buffer("score_precision", torch.eye(a).repeat(n, 1, 1))
            self.register_buffer("score_logdet", torch.zeros(n))
            self.register_buffer("gain", torch.zeros(n, a, size))

    def forward(self, z: Tensor, r: Tensor | None = None) -> Tensor:
        """z (B, latent_dim), r (B, A) -> (B, m); the mixture also reads ``z[:, m]``, the
        conditional start reads r (None: every attribute at its median, r = 0)."""
        m = self.size
        if self.kind == "marginals":
            return marginal_map(z[:, :m], self.quantiles)
        if self.kind == "conditional" and self.components:
            return self._conditional_mixture(z, self.scores_at(r, len(z)))
        if self.kind == "conditional":
            line = self.intercept
            if self.attributes:
                line = line + self.scores_at(r, len(z)) @ self.slope
            return line + self._spread(z)
        if self.kind == "mixture":
            return self._spread(z)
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

    def _spread(self, z: Tensor) -> Tensor:
        """The fitted mixture's (N > 0) or marginals' draw from z, (B, m)."""
        m = self.size
        if self.components:
            return mixture_map(z[:, :m], z[:, m], self.cumulative, self.means, self.cholesky)
        return marginal_map(z[:, :m], self.quantiles)

    @torch.no_grad()
    def fit(self, values: Tensor, seed: int = 0, scores: Tensor | None = None) -> LatentStart:
        """Fit to the real coefficients (or codes) of the training meshes.

        Args:
            values: (N, m) whitened coefficients / codes.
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
        if self.kind == "conditional":
            design = torch.ones(len(x), 1 + self.attributes, dtype=torch.float64)
            if self.attributes:
                if scores is None or tuple(scores.shape) != (len(x), self.attributes):
                    raise ValueError(
                        f"the conditional start needs ({len(x)}, {self.attributes}) attribute "
                        f"scores, got {None if scores is None else tuple(scores.shape)}"
                    )
                s = scores.detach().double().cpu()
                s = (s - s.mean(0)) / s.std(0).clamp_min(1e-12)
                design[:, 1:] = s
                levels = torch.linspace(0, 1, MARGINAL_LEVELS, dtype=torch.float64)
                # Each level a real mesh's score (the nearest rank): with two humps, the
                # median by interpolation is the middle of the gap, a score no mesh has, and
                # r = 0 would start G there (anny-face's gender, age and fat).
                nearest = torch.quantile(s, levels, dim=0, interpolation="nearest")
                self.score_levels.copy_(nearest.T.float())
            if self.components:
                return self._fit_conditional_mixture(x, design[:, 1:], seed)
            coef = torch.linalg.lstsq(design, x).solution  # (1 + A, m)
            self.intercept.copy_(coef[0].float())
            self.slope.copy_(coef[1:].float())
            x = x - design @ coef  # residuals around the line
        if not self.components and self.kind in ("marginals", "conditional"):
            if len(x) < 2:
                raise ValueError("the marginals start needs at least 2 training meshes")
            levels = torch.linspace(0, 1, MARGINAL_LEVELS, dtype=torch.float64)
            self.quantiles.copy_(torch.quantile(x, levels, dim=0).float())
        elif self.components:
            gm = _mixture(x, self.components, seed)
            self._store_mixture(gm.weights_, gm.means_, gm.covariances_)
        return self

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
