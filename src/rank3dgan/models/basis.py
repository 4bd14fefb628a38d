"""A linear shape basis of the training meshes (PCA) and the generator that emits its
coefficients (``generator_output=basis:K``).

The paper's human meshes are samples of a 10-component PCA body model, and anny bodies are
reconstructed to 0.006 mm by 32 components: the data are low-dimensional. A generator that
makes K coefficients c of such a basis produces meshes ``mean + B c`` that stay in the data's
span by construction; their charts ``W (mean + B c)``, normalised as real charts are, are what
the critic, the chart FCN and mean-FID see, so nothing downstream changes.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from rank3dgan.geometry.torch_ops import sample_charts
from rank3dgan.models.config import GeneratorConfig
from rank3dgan.models.generator import GeneratorOutput, checked_inputs
from rank3dgan.models.latent_start import LatentStart, parse_start


@dataclass
class LinearBasis:
    """Mean mesh and the leading principal directions of a set of meshes in correspondence.

    A mesh is ``mean + sum_k coeff_k * std_k * components_k``; whitened coefficients have unit
    variance over the training set.
    """

    mean: Tensor
    """Mean mesh, shape (V, 3), metres."""
    components: Tensor
    """Orthonormal directions (flattened over V x 3), shape (K, V, 3)."""
    std: Tensor
    """Std of the training meshes along each direction, shape (K,), metres."""
    explained: float
    """Fraction of the training set's variance the K directions explain."""

    @classmethod
    def fit(cls, verts: Tensor, size: int) -> LinearBasis:
        """PCA of meshes.

        Args:
            verts: training meshes, shape (N, V, 3).
            size: K, directions to keep (at most min(N - 1, 3V)).

        Returns:
            The basis.

        Raises:
            ValueError: K < 1 or larger than the data allow.
        """
        n, v, _ = verts.shape
        if not 1 <= size <= min(n - 1, 3 * v):
            raise ValueError(
                f"basis size must be in [1, {min(n - 1, 3 * v)}] for {n} meshes of {v} "
                f"vertices, got {size}"
            )
        x = verts.reshape(n, -1).double()  # (N, 3V)
        mean, var, directions, total = _principal_directions(x, size)
        return cls(
            mean=mean.reshape(v, 3).float(),
            components=directions.reshape(size, v, 3).float(),
            std=var.sqrt().clamp_min(1e-12).float(),
            explained=float(var.sum() / max(total, 1e-300)),
        )

    @property
    def size(self) -> int:
        return int(self.components.shape[0])

    def coefficients(self, verts: Tensor) -> Tensor:
        """Whitened coefficients of meshes (B, V, 3) -> (B, K) (least squares, exact in span)."""
        d = (verts - self.mean).reshape(len(verts), -1)  # (B, 3V)
        return d @ self.components.reshape(self.size, -1).T / self.std

    def meshes(self, coefficients: Tensor) -> Tensor:
        """Whitened coefficients (B, K) -> meshes (B, V, 3)."""
        flat = (coefficients * self.std) @ self.components.reshape(self.size, -1)  # (B, 3V)
        return self.mean + flat.reshape(len(coefficients), *self.mean.shape)

    def state(self) -> dict:
        """Checkpoint form."""
        return {
            "mean": self.mean.cpu(),
            "components": self.components.cpu(),
            "std": self.std.cpu(),
            "explained": float(self.explained),
        }

    @classmethod
    def from_state(cls, state: dict) -> LinearBasis:
        return cls(
            state["mean"].float(),
            state["components"].float(),
            state["std"].float(),
            float(state["explained"]),
        )


_PCA_MEMO: OrderedDict[str, tuple[int, Tensor, Tensor, Tensor, float]] = OrderedDict()
"""The last PCAs of this process by content (a run's basis and its scorer read the same
training meshes), each kept at the largest size asked for: principal directions nest."""


def _principal_directions(x: Tensor, size: int) -> tuple[Tensor, Tensor, Tensor, float]:
    """The ``size`` leading principal directions of the rows of ``x``, remembered.

    The leading eigenvectors of the smaller of the Gram matrix x xᵀ and the scatter matrix
    xᵀ x (several times faster than an SVD of x: 2,700 lite bodies, 64 directions), exact to
    float64 rounding for directions whose variance is not at round-off level, then
    re-orthonormalised so the directions are orthonormal to rounding.

    Args:
        x: (N, D) float64.
        size: K ≤ min(N - 1, D).

    Returns:
        mean (D,), variances (K,) (with the N - 1 denominator), directions (K, D) and the
        total variance.
    """
    digest = hashlib.sha256(x.contiguous().numpy().tobytes()).hexdigest()
    hit = _PCA_MEMO.get(digest)
    if hit is not None and hit[0] >= size:
        _PCA_MEMO.move_to_end(digest)
        _, mean, var, directions, total = hit
        return mean, var[:size], directions[:size], total
    n, d = x.shape
    mean = x.mean(0)
    xc = x - mean
    eig, vec = _leading_eigenpairs(xc @ xc.T if n <= d else xc.T @ xc, size)
    if n <= d:
        floor = 1e-12 * float(eig[0].sqrt()) + 1e-300  # directions of no variance: any unit vector
        directions = (vec.T @ xc) / eig.sqrt().clamp_min(floor)[:, None]
    else:
        directions = vec.T
    q, r = torch.linalg.qr(directions.T)  # (D, K): orthonormal to rounding, signs kept
    directions = (q * torch.sign(torch.diagonal(r)).masked_fill(torch.diagonal(r) == 0, 1)).T
    var = eig / max(n - 1, 1)
    total = float((xc * xc).sum() / max(n - 1, 1))
    _PCA_MEMO[digest] = (size, mean, var, directions, total)
    while len(_PCA_MEMO) > 2:
        _PCA_MEMO.popitem(last=False)
    return mean, var, directions, total


def _leading_eigenpairs(matrix: Tensor, size: int) -> tuple[Tensor, Tensor]:
    """The ``size`` largest eigenvalues (descending, clamped at 0) of a symmetric (M, M) float64
    matrix and their eigenvectors (M, size): LAPACK's MRRR driver asked for those only."""
    import scipy.linalg

    m = len(matrix)
    eig, vec = scipy.linalg.eigh(
        matrix.numpy(), subset_by_index=[m - size, m - 1], driver="evr", check_finite=False
    )
    eig = torch.from_numpy(eig[::-1].copy()).clamp_min(0)
    return eig, torch.from_numpy(vec[:, ::-1].copy())


class BasisGenerator(nn.Module):
    """G(z, r) -> whitened basis coefficients -> mesh -> normalised charts.

    An MLP (ReLU, ``config.mlp_widths``) maps (z, r) to K coefficients; the mesh is
    ``basis.meshes(c)`` and the charts are ``normalize(W mesh)``, precomputed as one affine map
    (chart_mean + c @ chart_basis), so a step costs a (B, K) x (K, K_c 3 n^2) product.

    Args:
        config: ``output == "basis"``; ``basis_size`` must equal the basis's K.
        basis: the training set's basis.
        sampling: W, sparse (K_c n^2, V).
        normalize: the chart normalisation, raw charts (B, K_c, 3, n, n) -> normalised ones;
            must be affine ("dataset" or "residual").
        start: the fitted start of ``latent_skip`` (``config.latent_start``; None: an unfitted
            one, for loading a checkpoint's state dict, whose buffers hold the fit).
    """

    def __init__(
        self,
        config: GeneratorConfig,
        basis: LinearBasis,
        sampling: Tensor,
        normalize,
        start: LatentStart | None = None,
    ):
        super().__init__()
        if basis.size != config.basis_size:
            raise ValueError(f"basis has {basis.size} directions, config {config.basis_size}")
        self.config = config
        layers: list[nn.Module] = []
        width = config.latent_dim + config.num_attributes
        for w in config.mlp_widths:
            layers += [nn.Linear(width, w), nn.ReLU()]
            width = w
        layers.append(nn.Linear(width, basis.size))
        self.mlp = nn.Sequential(*layers)
        self.start: LatentStart | None = None
        if config.latent_skip:
            m = min(config.latent_dim, basis.size)
            self.start = (
                start
                if start is not None
                else LatentStart(config.latent_start, m, config.num_attributes)
            )
            if (self.start.kind, self.start.size) != (parse_start(config.latent_start)[0], m):
                raise ValueError(
                    f"start {self.start.kind} of {self.start.size} entries, config "
                    f"{config.latent_start} of {m}"
                )
        n = config.chart_size
        with torch.no_grad():
            mean_chart = normalize(sample_charts(sampling, basis.mean[None].to(sampling), n))
            zero = normalize(torch.zeros_like(mean_chart))
            comp = sampling_components(sampling, basis, n)  # (K, K_c, 3, n, n) raw, no mean
            chart_basis = normalize(comp) - zero  # linear part of the affine normalisation
        # Rebuilt from the stored basis with the network, so not in the state dict.
        self.register_buffer("mesh_mean", basis.mean.clone(), persistent=False)
        self.register_buffer(
            "mesh_basis", (basis.components * basis.std[:, None, None]).clone(), persistent=False
        )
        self.register_buffer("chart_mean", mean_chart[0].float(), persistent=False)
        self.register_buffer(
            "chart_basis", chart_basis.reshape(basis.size, -1).float(), persistent=False
        )
        # G's mean offset, fitted after training (training.recentre); zero while G trains.
        self.register_buffer("coefficient_offset", torch.zeros(basis.size), persistent=False)

    def set_epoch(self, epoch: int) -> None:
        """No epoch-dependent layers (kept for the training loop's interface)."""

    def coefficients(self, z: Tensor, r: Tensor | None = None) -> Tensor:
        """G's whitened coefficients (B, K) alone, without the charts (what the coefficient
        critic reads; ``forward(z, r).coefficients`` is the same tensor), less the fitted
        ``coefficient_offset`` (:mod:`rank3dgan.training.recentre`; zero until fitted)."""
        r = checked_inputs(self.config, z, r)
        c = self.mlp(torch.cat((z, r), dim=1))  # (B, K)
        if self.start is not None:  # G starts as the fitted start on the leading entries
            m = self.start.size
            c = torch.cat((c[:, :m] + self.start(z, r), c[:, m:]), dim=1)
        return c - self.coefficient_offset

    def start_path(self, z: Tensor, r: Tensor | None = None) -> Tensor | None:
        """The whitened coefficients (B, K) of the start alone, G's MLP at zero, where the
        start reads r (``conditional``); None where it does not (r moves nothing of it).

        The least-change penalty charges G's pairs only for what they move beyond this path,
        which already is the data's own slider."""
        if self.start is None or self.start.kind != "conditional":
            return None
        r = checked_inputs(self.config, z, r)
        s = self.start(z, r)  # (B, m)
        c = torch.zeros(len(z), self.config.basis_size).to(s)
        c[:, : self.start.size] = s
        return c

    def forward(self, z: Tensor, r: Tensor | None = None):
        """Generate.

        Args:
            z: (B, latent_dim).
            r: (B, A) or None when A = 0.

        Returns:
            GeneratorOutput with charts (B, K_c, 3, n, n), verts (B, V, 3) and coefficients
            (B, K).
        """
        c = self.coefficients(z, r)  # (B, K) whitened coefficients
        charts = (c @ self.chart_basis).reshape(-1, *self.chart_mean.shape) + self.chart_mean
        return GeneratorOutput(charts, self._meshes(c), c)

    def meshes(self, z: Tensor, r: Tensor | None = None) -> Tensor:
        """The meshes of :meth:`forward` (B, V, 3) without its charts: what calibration and
        sweeps read, at a fraction of the cost (no (B, K) x (K, K_c 3 n^2) product)."""
        return self._meshes(self.coefficients(z, r))

    def _meshes(self, c: Tensor) -> Tensor:
        return self.mesh_mean + torch.einsum("bk,kvc->bvc", c, self.mesh_basis)


def sampling_components(sampling: Tensor, basis: LinearBasis, size: int) -> Tensor:
    """Raw charts of the basis directions, W @ (std_k B_k): (K, K_c, 3, n, n)."""
    comps = (basis.components * basis.std[:, None, None]).to(sampling)
    return sample_charts(sampling, comps, size)
