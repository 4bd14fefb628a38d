"""Realism and diversity of any system's random samples against held-out real meshes, next to
the real-vs-real ceiling (docs/evaluation.md, docs/targets.md).

    report = distribution_report(model, dataset)          # Rank3DGAN or any baseline
    report["generated"]["cov"], report["real"]["one_nna"]

``samples`` random G(z, r) (z by the system's own recipe, r ~ U(-1, 1) per attribute on the
user's scale, both seeded) are compared with ``samples`` held-out meshes: MMD, COV and 1-NNA
(:mod:`rank3dgan.evaluation.distribution`), and the mean distance of each sample to its
nearest held-out mesh. The ceiling is the same with ``samples`` other real meshes (training
meshes) in place of the generated ones. Systems whose meshes share the template's faces are
compared by the exact per-vertex distance; the others (voxel, AtlasNet) by a symmetric Chamfer
distance on ``points`` surface samples per mesh (the real rows then use Chamfer as well, so a
row's figures are always comparable with its own ceiling), and the report says which. Given a
chart FCN, template-topology systems also get the mean-FID of the same samples' charts
(W of the dataset's template) against the held-out meshes' charts, beside the other real
meshes' mean-FID (the floor), so both figures come from one set of samples.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.distribution import mesh_distances, mmd_cov, one_nna
from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.evaluation.systems import as_system
from rank3dgan.geometry.pointcloud import surface_points

MM = 1000.0


def random_samples(system: Any, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` meshes G(z, r), z from ``sample_latents(count, seed)``, r ~ U(-1, 1)^A drawn
    from ``torch.Generator().manual_seed(seed)`` (as ``evaluate`` draws its random set)."""
    z = system.sample_latents(count, seed=seed)
    g = torch.Generator().manual_seed(seed)
    r = (torch.rand(count, len(system.attribute_names), generator=g) * 2 - 1).to(z.device)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for s in range(0, count, 64):
        out += system.mesh_list(z[s : s + 64], r[s : s + 64])
    return out


def chamfer_distances(clouds_a: torch.Tensor, clouds_b: torch.Tensor) -> np.ndarray:
    """Symmetric Chamfer distance between every pair of point clouds, in mm.

    Nearest neighbours by one k-d tree per cloud, queried with every point of the other set
    at once: O(N_a N_b P log P) instead of the O(N_a N_b P²) of all pairwise distances (300
    against 300 clouds of 1,024 points: about a minute instead of a quarter of an hour).

    Args:
        clouds_a: (N_a, P, 3) metres.
        clouds_b: (N_b, P, 3) metres.

    Returns:
        (N_a, N_b): (mean nearest distance a -> b + b -> a) / 2, float64.
    """
    from scipy.spatial import cKDTree

    a = clouds_a.detach().cpu().double().numpy()
    b = clouds_b.detach().cpu().double().numpy()
    a_to_b = np.empty((len(a), len(b)))
    b_to_a = np.empty((len(a), len(b)))
    flat_a, flat_b = a.reshape(-1, 3), b.reshape(-1, 3)
    for j in range(len(b)):  # every point of a to its nearest in cloud b_j
        d, _ = cKDTree(b[j]).query(flat_a, k=1)
        a_to_b[:, j] = d.reshape(len(a), -1).mean(1)
    for i in range(len(a)):  # every point of b to its nearest in cloud a_i
        d, _ = cKDTree(a[i]).query(flat_b, k=1)
        b_to_a[i, :] = d.reshape(len(b), -1).mean(1)
    return (a_to_b + b_to_a) / 2 * MM


def _clouds(meshes: list[tuple[np.ndarray, np.ndarray]], points: int, seed: int) -> torch.Tensor:
    """(N, points, 3) area-uniform surface samples; an empty mesh becomes a far-away cloud (it
    is then no one's nearest neighbour and counts as a miss)."""
    out = np.full((len(meshes), points, 3), 1e3, np.float32)
    for m, (v, f) in enumerate(meshes):
        if len(v) and len(f):
            out[m] = surface_points(v, f, points, np.random.default_rng(seed + m))
    return torch.from_numpy(out)


def set_metrics(d_aa: np.ndarray, d_ab: np.ndarray, d_bb: np.ndarray) -> dict[str, float]:
    """MMD, COV, 1-NNA and the nearest distance of a set A against a reference set B, from
    their distance blocks (N_a, N_a), (N_a, N_b), (N_b, N_b) in mm."""
    out = {**mmd_cov(d_ab), **one_nna(d_aa, d_ab, d_bb)}
    out["nearest_mm"] = float(np.asarray(d_ab).min(axis=1).mean())
    return out


def template_mean_fid(
    net: Any, dataset: Any, generated: np.ndarray, held: np.ndarray, other: np.ndarray
) -> dict[str, float]:
    """Mean-FID of generated and of other real meshes against held-out ones, on the charts
    W @ verts of the dataset's template (meshes (N, V, 3) in metres)."""
    from rank3dgan.charts.multichart import template_operators
    from rank3dgan.evaluation.frechet import mean_fid

    ops = template_operators(
        dataset.template_verts, dataset.faces, dataset.structure, dataset.chart_size
    )

    def features(verts: np.ndarray) -> np.ndarray:
        charts = torch.from_numpy(np.asarray(ops.sample(verts), np.float32))
        return net.features(charts).numpy()  # (N, K, D)

    f_held = features(held)
    return {
        "generated": mean_fid(features(generated), f_held)["mean_fid"],
        "real": mean_fid(features(other), f_held)["mean_fid"],
    }


def distribution_report(
    model: Any,
    dataset: Any,
    samples: int = 300,
    seed: int = 0,
    points: int = 1024,
    fcn: Any = None,
) -> dict[str, Any]:
    """COV / MMD / 1-NNA of random samples and of other real meshes against held-out ones.

    Args:
        model: a Rank3DGAN ``TrainedModel`` or a baseline model.
        dataset: the dataset it was trained on (``rank3dgan.data.Dataset``).
        samples: generated meshes, held-out meshes and other real meshes (each at most).
        seed: seeds z, r and the choice of meshes.
        points: surface samples per mesh for the Chamfer distance (other topologies only).
        fcn: a loaded chart FCN (``ChartFeatureNet``) of this dataset, for ``mean_fid``
            (template-topology systems only).

    Returns:
        ``{"distance": "per-vertex" | "chamfer", "samples": n, "generated": {...},
        "real": {...}}``, each with ``mmd_mm, cov, one_nna, one_nna_gen, one_nna_real,
        nearest_mm``; ``mean_fid`` ({"generated", "real"}, or None).

    Raises:
        EvaluationError: fewer than 4 held-out or other real meshes.
    """
    system = as_system(model)
    rng = np.random.default_rng(seed)
    holdout = np.flatnonzero(dataset.mesh_split == 1)
    train = np.flatnonzero(dataset.mesh_split == 0)
    n = min(samples, len(holdout), len(train))
    if n < 4:
        raise EvaluationError(
            f"{dataset.path}: {len(holdout)} held-out and {len(train)} training meshes; the "
            "distribution needs at least 4 of each"
        )
    held = np.asarray(dataset.verts[np.sort(rng.choice(holdout, n, replace=False))], np.float32)
    other = np.asarray(dataset.verts[np.sort(rng.choice(train, n, replace=False))], np.float32)
    meshes = random_samples(system, n, seed)
    faces = np.asarray(dataset.faces)
    template = bool(getattr(system, "fixed_topology", False)) and all(
        v.shape == held.shape[1:] and np.array_equal(f, faces) for v, f in meshes
    )
    fid = None
    if template:
        gen = np.stack([v for v, _ in meshes]).astype(np.float32)
        if fcn is not None:
            fid = template_mean_fid(fcn, dataset, gen, held, other)

        def dist(a, b):
            return mesh_distances(a, b)
    else:
        gen = _clouds(meshes, points, seed)
        held = _clouds([(v, faces) for v in held], points, seed + 10_000)
        other = _clouds([(v, faces) for v in other], points, seed + 20_000)
        dist = chamfer_distances
    d_hh = dist(held, held)
    return {
        "distance": "per-vertex" if template else "chamfer",
        "points": None if template else points,
        "samples": n,
        "seed": seed,
        "generated": set_metrics(dist(gen, gen), dist(gen, held), d_hh),
        "real": set_metrics(dist(other, other), dist(other, held), d_hh),
        "mean_fid": fid,
    }
