"""Where a basis generator starts: the fixed map its latent skip adds to the MLP's output.

With ``latent_skip``, G's leading m whitened coefficients (or decoder codes) are
``start(z) + MLP(z, r)``, so before any training G already samples a distribution fitted to
the real coefficients and the GAN learns the correction. Three starts:

- ``gaussian``: ``start(z) = z[:, :m]``, the Gaussian with the data's mean and covariance
  along the principal directions. anny's meshes come from bounded, often two-humped
  phenotype distributions, so the Gaussian's tails leave the data: on anny-face with age,
  gender and fat, its samples sit 8.7x as far from the nearest real face as held-out faces do.
- ``marginals``: each coefficient through the real data's own quantile function,
  ``start(z)_k = Q_k(Phi(z_k))`` (piecewise linear between ``levels`` quantiles): smooth in z,
  bounded by the data's range, the data's marginal shapes (anny-face: 2.5x).
- ``conditional``: the real coefficients' least-squares line on the attributes' real
  quantile positions u (their scorer's quantiles), plus each residual through its real
  quantile function: ``start(z, r) = a + ((r + 1) / 2) B + Q_res(Phi(z))``. G then starts
  with the slider the quantile loss asks for (r = -1 / +1 at the real data's lowest /
  highest quantile) and the data's spread around it; a two-humped attribute (gender) is the
  line's job, not z's. ``conditional:N`` draws the residuals from a Gaussian mixture of N
  components fitted to them instead (as ``mixture:N`` does the coefficients).
- ``mixture:N``: a Gaussian mixture of N full-covariance components (scikit-learn's EM) on
  the coefficients; the spare latent entry ``z[:, m]`` picks the component through Phi and
  ``z[:, :m]`` is the draw within it, ``mean_j + L_j z``. Smooth within a component,
  piecewise in ``z[:, m]`` (anny-face: 1.3x, the closest to the data).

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


def parse_start(text: str) -> tuple[str, int]:
    """``"gaussian"`` / ``"marginals"`` / ``"conditional[:N]"`` / ``"mixture:N"`` -> (kind,
    N or 0): N mixture components (for ``conditional``, of the residuals; 0: marginals).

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
    levels = quantiles.shape[0]
    x = _phi(z) * (levels - 1)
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
        if self.kind == "conditional":
            self.register_buffer("intercept", torch.zeros(size))
            self.register_buffer("slope", torch.zeros(attributes, size))
        if self.kind == "marginals" or (self.kind == "conditional" and not self.components):
            levels = torch.linspace(0, 1, MARGINAL_LEVELS)[:, None]
            # Until fitted (or loaded): the standard normal's own quantiles, i.e. ~identity.
            normal = torch.special.ndtri(levels.clamp(1e-3, 1 - 1e-3)).expand(-1, size)
            self.register_buffer("quantiles", normal.contiguous().clone())
        elif self.components:
            n = self.components
            self.register_buffer("cumulative", torch.arange(1, n + 1, dtype=torch.float32) / n)
            self.register_buffer("means", torch.zeros(n, size))
            self.register_buffer("cholesky", torch.eye(size).repeat(n, 1, 1))

    def forward(self, z: Tensor, r: Tensor | None = None) -> Tensor:
        """z (B, latent_dim), r (B, A) -> (B, m); the mixture also reads ``z[:, m]``, the
        conditional start reads r (None: every attribute at its median, r = 0)."""
        m = self.size
        if self.kind == "marginals":
            return marginal_map(z[:, :m], self.quantiles)
        if self.kind == "conditional":
            u = 0.5 if r is None or self.attributes == 0 else (r + 1) / 2  # (B, A)
            line = self.intercept + (u @ self.slope if self.attributes else 0.0)
            return line + self._spread(z)
        if self.kind == "mixture":
            return self._spread(z)
        return z[:, :m]

    def _spread(self, z: Tensor) -> Tensor:
        """The fitted mixture's (N > 0) or marginals' draw from z, (B, m)."""
        m = self.size
        if self.components:
            return mixture_map(z[:, :m], z[:, m], self.cumulative, self.means, self.cholesky)
        return marginal_map(z[:, :m], self.quantiles)

    @torch.no_grad()
    def fit(self, values: Tensor, seed: int = 0, positions: Tensor | None = None) -> LatentStart:
        """Fit to the real coefficients (or codes) of the training meshes.

        Args:
            values: (N, m) whitened coefficients / codes.
            seed: the mixture's initialisation.
            positions: (N, A) the meshes' real quantiles per attribute, in [0, 1]
                (``conditional``; required there when A > 0).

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
                if positions is None or tuple(positions.shape) != (len(x), self.attributes):
                    raise ValueError(
                        f"the conditional start needs ({len(x)}, {self.attributes}) quantile "
                        f"positions, got {None if positions is None else tuple(positions.shape)}"
                    )
                design[:, 1:] = positions.detach().double().cpu()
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
            from sklearn.mixture import GaussianMixture

            n = self.components
            if len(x) < 2 * n:
                raise ValueError(
                    f"a mixture of {n} components needs at least {2 * n} training meshes, "
                    f"got {len(x)}"
                )
            gm = GaussianMixture(n, covariance_type="full", random_state=seed, reg_covar=1e-4)
            gm.fit(x.numpy())
            order = np.argsort(-gm.weights_)
            weights = torch.as_tensor(gm.weights_[order])
            self.cumulative.copy_((weights.cumsum(0) / weights.sum()).float())
            self.cumulative[-1] = 1.0
            self.means.copy_(torch.as_tensor(gm.means_[order]).float())
            self.cholesky.copy_(
                torch.linalg.cholesky(torch.as_tensor(gm.covariances_[order])).float()
            )
        return self
