"""AtlasNet's pieces, pure functions and networks: uv grids and their triangulated patch meshes,
seeded surface point clouds and the one metric box they live in, the PointNet and patch-decoder
networks, a Chamfer loss with a cheap backward, and the Gaussian fitted to the shape codes.
Training and the loaded model (:mod:`rank3dgan.baselines.atlasnet`) put them together.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn

from rank3dgan.baselines.common import BaselineError
from rank3dgan.geometry.pointcloud import surface_points

BOX_MARGIN = 1.1
"""The box's half-extent over the training points' half-range: tanh never needs to saturate."""

# --- patches and meshes --------------------------------------------------------------------


def uv_grid(g: int) -> np.ndarray:
    """The g x g grid of the unit square, vertex i * g + j at (u, v) = (j, i) / (g - 1).

    Returns:
        (g * g, 2) float32.
    """
    t = np.linspace(0.0, 1.0, g, dtype=np.float32)
    v, u = np.meshgrid(t, t, indexing="ij")  # (g, g) each
    return np.stack([u.ravel(), v.ravel()], axis=1)


def patch_faces(g: int) -> np.ndarray:
    """Triangles of one g x g uv grid (two per cell, counter-clockwise in uv).

    Returns:
        (2 (g - 1)^2, 3) int64 indices into ``uv_grid(g)``.
    """
    if g < 2:
        raise BaselineError(f"a patch grid needs g >= 2, got {g}")
    i, j = np.meshgrid(np.arange(g - 1), np.arange(g - 1), indexing="ij")
    a = (i * g + j).ravel()  # (g-1)^2 cell corners at (u, v) = (j, i)
    b, c, d = a + 1, a + g, a + g + 1  # (j+1, i), (j, i+1), (j+1, i+1)
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)


def patch_mesh(grid_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K decoded uv grids as one triangle mesh (each patch a disk, all oriented alike).

    Args:
        grid_points: (K, g * g, 3) the decoder's output on ``uv_grid(g)``, per patch.

    Returns:
        verts (K g^2, 3) float32 and faces (K 2 (g-1)^2, 3) int64, patch k's offset by k g^2.
    """
    k, n, _ = grid_points.shape
    g = math.isqrt(n)
    if g * g != n:
        raise BaselineError(f"a patch has {n} points, not a square grid's g * g")
    faces = patch_faces(g)[None] + (np.arange(k) * n)[:, None, None]  # (K, F_patch, 3)
    return grid_points.reshape(k * n, 3).astype(np.float32), faces.reshape(-1, 3)


# --- clouds and the box ----------------------------------------------------------------------


def sample_clouds(verts: np.ndarray, faces: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``count`` area-uniform surface points of every mesh, from one seeded generator.

    Args:
        verts: (N, V, 3) metres; faces: (F, 3).

    Returns:
        (N, count, 3) float32 metres.
    """
    rng = np.random.default_rng(seed)
    return np.stack([surface_points(np.asarray(v), faces, count, rng) for v in verts])


def fit_box(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The one box of all training clouds: centre of their bounds, half of the largest side.

    Args:
        points: (N, P, 3) metres.

    Returns:
        centre (3,) float64 and half-extent (a float, metres, times ``BOX_MARGIN``).
    """
    flat = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    half = float((hi - lo).max()) / 2 * BOX_MARGIN
    if not half > 0:
        raise BaselineError("the training meshes have no extent: nothing to learn")
    return (lo + hi) / 2, half


def normalise(points: Tensor, centre: Tensor, half: Tensor) -> Tensor:
    """Metres -> box coordinates ([-1, 1] on the training points). points (..., 3)."""
    return (points - centre) / half


def denormalise(points: Tensor, centre: Tensor, half: Tensor) -> Tensor:
    """Box coordinates -> metres, the inverse of ``normalise``. points (..., 3)."""
    return points * half + centre


# --- networks ------------------------------------------------------------------------------


class PointNet(nn.Module):
    """Shared per-point MLP (Linear + BN, ReLU but after the last), max pool, then a head MLP.

    (B, P, 3) -> (B, out). The encoder (head () to the bottleneck) and the ranker (a hidden head
    to A scores) are both PointNets.
    """

    def __init__(self, widths: tuple[int, ...], head: tuple[int, ...], out: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = 3
        for n, w in enumerate(widths):
            layers += [nn.Linear(c, w), nn.BatchNorm1d(w)]
            layers += [nn.ReLU()] if n < len(widths) - 1 else []
            c = w
        self.point_mlp = nn.Sequential(*layers)
        tail: list[nn.Module] = []
        for w in head:
            tail += [nn.Linear(c, w), nn.ReLU()]
            c = w
        self.head = nn.Sequential(*tail, nn.Linear(c, out))

    def forward(self, points: Tensor) -> Tensor:
        b, p, _ = points.shape
        f = self.point_mlp(points.reshape(b * p, 3)).reshape(b, p, -1)  # (B, P, C)
        return self.head(f.max(dim=1).values)


class PatchDecoder(nn.Module):
    """K independent MLPs [uv, latent] -> tanh 3D point, evaluated as batched matmuls.

    The first layer's latent part is computed once per (cloud, patch), not once per point.
    """

    def __init__(self, patches: int, latent: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        dims = (*widths, 3)

        def init(*shape: int, fan_in: int) -> nn.Parameter:
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default
            return nn.Parameter(torch.empty(*shape).uniform_(-bound, bound))

        fan0 = 2 + latent
        self.uv_weight = init(patches, 2, dims[0], fan_in=fan0)
        self.latent_weight = init(patches, latent, dims[0], fan_in=fan0)
        self.bias0 = init(patches, 1, dims[0], fan_in=fan0)
        self.weights = nn.ParameterList(
            init(patches, a, b, fan_in=a) for a, b in zip(dims[:-1], dims[1:], strict=True)
        )
        self.biases = nn.ParameterList(
            init(patches, 1, b, fan_in=a) for a, b in zip(dims[:-1], dims[1:], strict=True)
        )

    def forward(self, latent: Tensor, uv: Tensor) -> Tensor:
        """
        Args:
            latent: (B, L + A) codes concatenated with r.
            uv: (K, P, 2) points of the unit square per patch, shared by the batch.

        Returns:
            (B, K, P, 3) points in box coordinates.
        """
        k, p, _ = uv.shape
        b = latent.shape[0]
        lat = torch.einsum("bl,klh->kbh", latent, self.latent_weight)  # (K, B, H)
        pos = torch.bmm(uv, self.uv_weight) + self.bias0  # (K, P, H)
        h = torch.relu(pos[:, None] + lat[:, :, None]).reshape(k, b * p, -1)  # (K, BP, H)
        for n, (w, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(bias, h, w)
            h = torch.relu(h) if n < len(self.weights) - 1 else torch.tanh(h)
        return h.reshape(k, b, p, 3).transpose(0, 1)


# --- losses and codes ----------------------------------------------------------------------


def chamfer_loss(a: Tensor, b: Tensor) -> Tensor:
    """``chamfer(a, b)`` with a cheap backward: the nearest points are found without a graph,
    and only the (B, P + Q) matched distances are differentiated (the same gradient).

    Args:
        a: (B, P, 3); b: (B, Q, 3).

    Returns:
        (B,) mean squared distance a -> b plus b -> a.
    """
    with torch.no_grad():
        # two contiguous reductions: argmin over dim 1 of one (B, P, Q) block is ~4x slower
        near_b = torch.cdist(a, b).argmin(dim=2)  # (B, P)
        near_a = torch.cdist(b, a).argmin(dim=2)  # (B, Q)
    to_b = torch.gather(b, 1, near_b[..., None].expand(-1, -1, 3))  # (B, P, 3)
    to_a = torch.gather(a, 1, near_a[..., None].expand(-1, -1, 3))  # (B, Q, 3)
    return (a - to_b).square().sum(-1).mean(1) + (b - to_a).square().sum(-1).mean(1)


def fit_code_gaussian(codes: Tensor, ridge: float = 1e-4) -> tuple[Tensor, Tensor]:
    """Mean and Cholesky factor of the codes' covariance plus ``ridge`` x its mean variance.

    Args:
        codes: (N, L).

    Returns:
        mean (L,) and lower-triangular L (L, L), float32: c = mean + L z for z ~ N(0, I).
    """
    c = codes.double()
    mean = c.mean(dim=0)
    cov = torch.cov(c.T) if len(c) > 1 else torch.zeros(c.shape[1], c.shape[1]).double()
    cov = cov + (ridge * cov.diagonal().mean() + 1e-12) * torch.eye(len(mean), dtype=c.dtype)
    return mean.float(), torch.linalg.cholesky(cov).float()
