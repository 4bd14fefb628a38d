"""Measures of meshes that need no correspondence with the template, so that every system's
output (template meshes, marching-cubes meshes, AtlasNet's patch soups) is measured one way.

- ``height``, ``width``, ``depth``: the extents of the surface (metres).
- ``volume`` (litres): the exact signed volume of a closed mesh; for an open surface (a patch
  soup), the volume of the occupancy grid its dense surface samples enclose once the sampled
  shell is thickened by two cells (sealing gaps up to about four cells) and thinned back.
- ``arm_angle`` (degrees) and ``arm_length`` (metres), for bodies: the hand tips are the
  points geodesically farthest from the soles inside the body's occupancy grid, one per side
  (an arm is longer than the neck-to-head-top span, so in every pose the farthest points are
  the hands); the neck is taken on the body's midline at ``neck_ratio`` of the head top's
  height above the soles. The angle is the raised-arms attribute's definition (each hand's
  angle at the neck from straight down, in the front plane, summed over both hands); the length
  is the mean neck-to-hand-tip distance. ``calibrate_neck_ratio`` fits the ratio on real
  meshes with landmarks, and the test measures the agreement with the landmark measure.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rank3dgan.geometry.pointcloud import surface_area, surface_points
from rank3dgan.geometry.voxelize import voxelize

Mesh = tuple[np.ndarray, np.ndarray]


def is_closed(faces: np.ndarray) -> bool:
    """Whether every edge of a triangle mesh is shared by exactly two faces, once each way."""
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return False
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    directed = np.unique(e, axis=0)
    if len(directed) != len(e):
        return False
    undirected, counts = np.unique(np.sort(e, axis=1), axis=0, return_counts=True)
    return bool((counts == 2).all()) and len(undirected) * 2 == len(e)


def signed_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (m^3) of a closed, outward-oriented mesh (divergence theorem)."""
    t = np.asarray(verts, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def occupancy(
    verts: np.ndarray, faces: np.ndarray, cell: float, closed: bool | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The body's occupancy grid with cubic cells of side ``cell`` (metres).

    A closed mesh is voxelised by ray parity; an open one by its surface samples (one per
    (cell / 3)^2 of area): the shell they mark, thickened by two cells, filled, and thinned
    by two cells.

    Returns:
        occ (X, Y, Z) bool and lo (3,), the centre of cell (0, 0, 0) minus cell / 2.
    """
    from scipy import ndimage

    v = np.asarray(verts, dtype=np.float64)
    closed = is_closed(faces) if closed is None else closed
    pad = 3 * cell
    lo = v.min(axis=0) - pad
    dims = np.ceil((v.max(axis=0) + pad - lo) / cell).astype(int)
    if closed:
        res = int(dims.max())
        occ = voxelize(v, faces, lo, lo + res * cell, res)[: dims[0], : dims[1], : dims[2]]
        return occ, lo
    count = int(min(400_000, max(10_000, surface_area(v, faces) / (cell / 3) ** 2)))
    pts = surface_points(v, faces, count, np.random.default_rng(0))
    idx = np.clip(((pts - lo) / cell).astype(int), 0, dims - 1)
    shell = np.zeros(tuple(dims), dtype=bool)
    shell[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    # Thicken the sampled shell by two cells so that no gap between samples lets the outside
    # in, fill what it encloses, then take the two cells back off.
    ball = ndimage.generate_binary_structure(3, 1)
    filled = ndimage.binary_fill_holes(ndimage.binary_dilation(shell, ball, iterations=2))
    return ndimage.binary_erosion(filled, ball, iterations=2), lo


def mesh_volume_litres(verts: np.ndarray, faces: np.ndarray, cell: float = 0.01) -> float:
    """Volume in litres: exact for a closed mesh, by occupancy for an open surface."""
    if is_closed(faces):
        return 1000.0 * signed_volume(verts, faces)
    occ, _ = occupancy(verts, faces, cell, closed=False)
    return 1000.0 * float(occ.sum()) * cell**3


def arm_landmarks(
    occ: np.ndarray, lo: np.ndarray, cell: float, neck_ratio: float, up: int = 2
) -> dict[str, np.ndarray]:
    """Hand tips and the neck of a body's occupancy grid (see the module docstring).

    Returns:
        "hand_left", "hand_right", "neck": (3,) positions in metres; "head_top_height" and
        "sole_height" as (1,) arrays.
    """
    from skimage.graph import MCP_Geometric

    if up != 2:
        raise ValueError("arm landmarks assume z up")
    inside = np.argwhere(occ)  # (C, 3)
    if len(inside) < 8:
        raise ValueError("the occupancy grid is (nearly) empty: no body to find arms on")
    z_cells = inside[:, 2]
    soles = inside[z_cells <= z_cells.min() + 1]
    cost = np.where(occ, 1.0, np.inf)
    dist, _ = MCP_Geometric(cost, fully_connected=True).find_costs([tuple(s) for s in soles])
    g = dist[tuple(inside.T)]  # (C,) geodesic cells from the soles
    centre = lo + (inside + 0.5) * cell  # (C, 3) metres
    lower = centre[:, 2] < np.percentile(centre[:, 2], 40)
    x_mid = float(np.median(centre[lower, 0]))
    finite = np.isfinite(g)
    left = finite & (centre[:, 0] > x_mid)
    right = finite & (centre[:, 0] < x_mid)
    midline = finite & (np.abs(centre[:, 0] - x_mid) < 2 * cell)
    direct = midline & (g * cell - (centre[:, 2] - centre[:, 2].min()) < 0.15)
    if not (left.any() and right.any() and direct.any()):
        raise ValueError("no hand on one side or no head on the midline reachable from the soles")
    hand_left = centre[np.flatnonzero(left)[np.argmax(g[left])]]
    hand_right = centre[np.flatnonzero(right)[np.argmax(g[right])]]
    top = centre[np.flatnonzero(direct)[np.argmax(centre[direct, 2])]]
    sole = float(centre[:, 2].min() - cell / 2)
    neck_z = sole + neck_ratio * (top[2] + cell / 2 - sole)
    torso = midline & (np.abs(centre[:, 2] - neck_z) < cell)
    neck_y = float(np.median(centre[torso, 1])) if torso.any() else float(top[1])
    return {
        "hand_left": hand_left,
        "hand_right": hand_right,
        "neck": np.array([x_mid, neck_y, neck_z]),
        "head_top_height": np.array([top[2] + cell / 2 - sole]),
        "sole_height": np.array([sole]),
    }


def arm_measures(hand_left: np.ndarray, hand_right: np.ndarray, neck: np.ndarray) -> tuple:
    """(arm_angle in degrees, arm_length in metres) from the hand tips and neck (3,) each."""
    d = np.stack([hand_left, hand_right]) - neck  # (2, 3)
    phi = np.arctan2(np.abs(d[:, 0]), -d[:, 2])
    return float(np.degrees(phi.sum())), float(np.linalg.norm(d, axis=1).mean())


def shape_measures(
    meshes: Sequence[Mesh],
    arms: bool = False,
    neck_ratio: float = 0.83,
    cell: float = 0.02,
) -> dict[str, np.ndarray]:
    """Correspondence-free measures of meshes (see the module docstring).

    Args:
        meshes: M meshes, each verts (V_m, 3) metres (z up) and faces (F_m, 3).
        arms: also measure arm_angle and arm_length (bodies).
        neck_ratio: neck height / head-top height above the soles (``calibrate_neck_ratio``).
        cell: occupancy cell for the arm landmarks (and open-surface volumes: cell / 2).

    Returns:
        name -> (M,) float64; NaN for an empty mesh (and the arm measures NaN where no hands
        or head can be found).
    """
    names = ["height", "width", "depth", "volume"] + (["arm_angle", "arm_length"] if arms else [])
    out = {name: np.full(len(meshes), np.nan) for name in names}
    for m, (verts, faces) in enumerate(meshes):
        v = np.asarray(verts, dtype=np.float64)
        if len(v) == 0 or len(faces) == 0:
            continue
        ext = v.max(axis=0) - v.min(axis=0)
        out["height"][m], out["width"][m], out["depth"][m] = ext[2], ext[0], ext[1]
        out["volume"][m] = mesh_volume_litres(v, faces, cell / 2)
        if arms:
            occ, lo = occupancy(v, faces, cell)
            try:
                lm = arm_landmarks(occ, lo, cell, neck_ratio)
            except ValueError:  # not a body the arms can be found on: NaN, counted as such
                continue
            out["arm_angle"][m], out["arm_length"][m] = arm_measures(
                lm["hand_left"], lm["hand_right"], lm["neck"]
            )
    return out


def calibrate_neck_ratio(
    verts: np.ndarray, faces: np.ndarray, neck: int, cell: float = 0.02
) -> float:
    """The median neck height / head-top height (above the soles) of real meshes whose neck
    vertex id is known: (N, V, 3) meshes on shared faces."""
    ratios = []
    for v in np.asarray(verts, dtype=np.float64):
        occ, lo = occupancy(v, faces, cell, closed=True)
        lm = arm_landmarks(occ, lo, cell, 0.8)
        sole = lm["sole_height"][0]
        ratios.append((v[neck, 2] - sole) / lm["head_top_height"][0])
    return float(np.median(ratios))
