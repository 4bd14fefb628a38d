"""Surface point samples of meshes and the Chamfer distance between point clouds.

    pts = surface_points(verts, faces, 10_000, np.random.default_rng(0))  # (10000, 3)
    d = chamfer(torch.as_tensor(a), torch.as_tensor(b))                  # (B,) mean sq. dist.

These work on any triangle mesh or triangle soup (no correspondence, no closedness), so every
system's output (template meshes, marching-cubes meshes, AtlasNet patches) is compared the same
way.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


def surface_points(
    verts: np.ndarray, faces: np.ndarray, count: int, rng: np.random.Generator
) -> np.ndarray:
    """Points drawn uniformly by area over a mesh's surface.

    Args:
        verts: (V, 3).
        faces: (F, 3) int.
        count: points to draw.
        rng: the random source (fixed seed: reproducible samples).

    Returns:
        (count, 3) float32.

    Raises:
        ValueError: the mesh has no area.
    """
    v = np.asarray(verts, dtype=np.float64)
    tri = v[np.asarray(faces, dtype=np.int64)]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = area.sum()
    if not total > 0:
        raise ValueError("cannot sample a surface of zero area")
    face = rng.choice(len(tri), size=count, p=area / total)
    u, w = rng.random(count), rng.random(count)
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    t = tri[face]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + w[:, None] * (t[:, 2] - t[:, 0])
    return pts.astype(np.float32)


def surface_area(verts: np.ndarray, faces: np.ndarray) -> float:
    """Total triangle area of a mesh (V, 3), (F, 3)."""
    tri = np.asarray(verts, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    return float(
        0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    )


def chamfer(a: Tensor, b: Tensor, chunk: int = 4096) -> Tensor:
    """Symmetric Chamfer distance: mean squared distance from each point of a to b plus from
    each point of b to a (the AtlasNet loss).

    Args:
        a: (B, P, 3) or (P, 3).
        b: (B, Q, 3) or (Q, 3).
        chunk: points of a per distance block (bounds the memory to B x chunk x Q).

    Returns:
        (B,) distances (a scalar tensor for unbatched input), in squared input units.
    """
    single = a.dim() == 2
    if single:
        a, b = a[None], b[None]
    a_to_b = []
    b_to_a = None
    for start in range(0, a.shape[1], chunk):
        d = torch.cdist(a[:, start : start + chunk], b).square()  # (B, c, Q)
        a_to_b.append(d.min(dim=2).values)
        m = d.min(dim=1).values  # (B, Q)
        b_to_a = m if b_to_a is None else torch.minimum(b_to_a, m)
    out = torch.cat(a_to_b, dim=1).mean(dim=1) + b_to_a.mean(dim=1)
    return out[0] if single else out
