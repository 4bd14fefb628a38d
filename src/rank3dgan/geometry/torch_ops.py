"""W and L as torch sparse matrices, for charts and meshes on the training device (CPU/CUDA).

Same layouts as :mod:`rank3dgan.geometry.operators`: charts ``(B, K, 3, n, n)`` <->
channel-last rows ``(K n^2, B*3)``; meshes ``(B, V, 3)`` <-> ``(V, B*3)``. Gradients flow
through the dense operand, so generated charts can be lifted inside a loss.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import torch


def to_torch_sparse(
    matrix: sp.spmatrix, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """A scipy sparse matrix as a coalesced torch COO tensor on ``device``.

    Args:
        matrix: shape (R, C).
        device: target device.
        dtype: value type.

    Returns:
        Sparse tensor of shape (R, C).
    """
    coo = sp.coo_matrix(matrix)
    index = torch.from_numpy(np.stack([coo.row, coo.col]).astype(np.int64))
    values = torch.from_numpy(coo.data).to(dtype)
    return torch.sparse_coo_tensor(
        index, values, coo.shape, device=device, check_invariants=False
    ).coalesce()


def sample_charts(sampling: torch.Tensor, verts: torch.Tensor, size: int) -> torch.Tensor:
    """Charts of meshes in correspondence: ``W @ verts``.

    Args:
        sampling: W, sparse (K n^2, V).
        verts: shape (B, V, 3).
        size: grid size n.

    Returns:
        Charts, shape (B, K, 3, n, n).
    """
    b, v, _ = verts.shape
    flat = verts.permute(1, 0, 2).reshape(v, b * 3)  # (V, B*3)
    out = torch.sparse.mm(sampling, flat)  # (K n^2, B*3)
    k = sampling.shape[0] // (size * size)
    return out.reshape(k, size, size, b, 3).permute(3, 0, 4, 1, 2)  # (B, K, 3, n, n)


def lift_charts(lift: torch.Tensor, charts: torch.Tensor) -> torch.Tensor:
    """Meshes from charts: ``L @ charts``.

    Args:
        lift: L, sparse (V, K n^2).
        charts: shape (B, K, 3, n, n).

    Returns:
        Vertices, shape (B, V, 3).
    """
    b, k, _, n, _ = charts.shape
    flat = charts.permute(1, 3, 4, 0, 2).reshape(k * n * n, b * 3)  # (K n^2, B*3)
    out = torch.sparse.mm(lift, flat)  # (V, B*3)
    return out.reshape(-1, b, 3).permute(1, 0, 2)
