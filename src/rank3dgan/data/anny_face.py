"""anny faces: the disk face patch, expressions from the 52 face units, identity attributes.

The ``head`` label of topology ``anny`` is genus 0 with four loops (neck, lip line, two eyes).
The lip and eye loops are closed with centroid fans (closing the mouth, as the paper did), then
the head faces touching the 10 cm ball (Dijkstra, along edges) around the nose tip are kept: a
disk of 1,789 V / 3,506 F.
"""

from __future__ import annotations

import functools

import numpy as np

from rank3dgan.data import anny_model
from rank3dgan.data.anny_body import BODY_VERTS, TEMPLATE_PHENOTYPES, phenotype_matrix
from rank3dgan.data.meshops import Submesh, boundary_loops, cut_and_fill, geodesic_distance

PATCH_RADIUS = 0.10  # metres of edge-path distance from the nose tip
EXPRESSIONS = ("anger", "disgust", "fear", "happy", "sad", "surprise")
IDENTITY = ("gender", "age", "fat")
PART_NAMES = ("skin", "nose", "mouth", "eyes")
# Geodesic radii (m) of the face regions around their centres (measured).
REGION_RADII = {"nose": 0.03, "mouth": 0.035, "eyes": 0.025}

# Face-unit recipes of the six BFM-2017 expressions, at full intensity.
_SIDES = ("Left", "Right")
RECIPES: dict[str, dict[str, float]] = {
    "happy": {"mouthSmile*": 1.0, "cheekSquint*": 0.6, "eyeSquint*": 0.3},
    "surprise": {"jawOpen": 0.5, "browInnerUp": 1.0, "browOuterUp*": 1.0, "eyeWide*": 1.0},
    "anger": {"browDown*": 1.0, "noseSneer*": 0.6, "mouthPress*": 0.7, "eyeSquint*": 0.5},
    "sad": {"browInnerUp": 0.8, "mouthFrown*": 1.0, "mouthShrugLower": 0.5, "eyeBlink*": 0.3},
    "disgust": {
        "noseSneer*": 1.0,
        "mouthUpperUp*": 0.8,
        "browDown*": 0.5,
        "mouthShrugUpper": 0.5,
    },
    "fear": {"browInnerUp": 1.0, "eyeWide*": 1.0, "mouthStretch*": 1.0, "jawOpen": 0.2},
}
# MakeHuman targets of face fullness: "fat" t in [0, 1] maps to w = 2t - 1 in [-1, 1], adding
# w times the -incr targets for w > 0 and |w| times the -decr targets for w < 0.
FAT_TARGETS = ("head/head-fat", "cheek/l-cheek-volume", "cheek/r-cheek-volume")
FACE_TEMPLATE = {**TEMPLATE_PHENOTYPES}


def recipe_matrix(labels: list[str]) -> np.ndarray:
    """(6, 52) face-unit weights per unit intensity of each expression in `EXPRESSIONS` order."""
    out = np.zeros((len(EXPRESSIONS), len(labels)))
    for e, name in enumerate(EXPRESSIONS):
        for unit, w in RECIPES[name].items():
            units = [unit[:-1] + s for s in _SIDES] if unit.endswith("*") else [unit]
            for u in units:
                out[e, labels.index(u)] = w
    return out


def facial_actions(intensity: np.ndarray, labels: list[str]) -> np.ndarray:
    """Face-unit weights of mixed expressions.

    Args:
        intensity: (B, 6) expression intensities in [0, 1], `EXPRESSIONS` order.
        labels: the model's 52 face-unit names.

    Returns:
        (B, 52) weights, the recipes summed and clipped to [0, 1].
    """
    return np.clip(intensity @ recipe_matrix(labels), 0.0, 1.0)


@functools.cache
def fat_targets() -> tuple[np.ndarray, np.ndarray]:
    """(incr, decr) displacement fields, each (Vs, 3) float32 on topology ``anny``, metres."""
    import roma
    import torch
    from anny.models.full_model import load_blend_shape
    from anny.paths import get_anny_root_dir

    model = anny_model.load_model(anny_model.FULL)
    root = get_anny_root_dir() / "data/mpfb2/targets"
    # Targets are in decimetres, Y up; the model is in metres, Z up (as anny's loader does).
    world = roma.Linear(0.1 * roma.euler_to_rotmat("X", [90], degrees=True, dtype=torch.float64))[
        None
    ]
    idx = model.base_mesh_vertex_indices
    fields = []
    for suffix in ("incr", "decr"):
        total = np.zeros((len(idx), 3), dtype=np.float32)
        for t in FAT_TARGETS:
            d = load_blend_shape(root / f"{t}-{suffix}.target.gz", 19158, world, torch.float64)
            total += d[idx].numpy().astype(np.float32)
        fields.append(total)
    return fields[0], fields[1]


def fat_displacement(fat: np.ndarray) -> np.ndarray:
    """(B,) fat in [0, 1] -> (B, Vs, 3) displacement."""
    incr, decr = fat_targets()
    w = 2.0 * np.asarray(fat, dtype=np.float32) - 1.0
    return np.maximum(w, 0)[:, None, None] * incr + np.maximum(-w, 0)[:, None, None] * decr


def _template_rest() -> np.ndarray:
    model = anny_model.load_model(anny_model.FULL)
    return anny_model.rest_vertices(model, phenotype_matrix(FACE_TEMPLATE, 1))[0]


@functools.cache
def face_patch() -> tuple[Submesh, int]:
    """The face disk on topology ``anny`` and its nose-tip vertex (id in the patch)."""
    from anny.face_segmentation import get_face_segmentation_mask

    model = anny_model.load_model(anny_model.FULL)
    faces = model.faces.numpy().astype(np.int64)
    head = get_face_segmentation_mask(model, ["head"]).numpy() & (faces < BODY_VERTS).all(axis=1)
    rest = _template_rest()
    loops = boundary_loops(faces[head])
    # The neck is the lowest loop; the other three (lips, eyes) are closed.
    neck = int(np.argmin([rest[lp, 2].mean() for lp in loops]))
    head_sub = cut_and_fill(faces, head, np.arange(len(loops)) != neck)
    verts = head_sub.apply(rest)
    mouth_z = verts[len(head_sub.source_ids) :, 2].min()  # the lowest fill is the mouth
    mid = np.flatnonzero((np.abs(verts[:, 0]) < 1e-4) & (verts[:, 2] > mouth_z))
    mid = mid[mid < len(head_sub.source_ids)]
    nose_src = int(head_sub.source_ids[mid[np.argmin(verts[mid, 1])]])
    dist = geodesic_distance(
        verts, head_sub.faces, np.array([head_sub.to_output(np.array([nose_src]))[0]])
    )
    # Keep the head faces that touch the ball of the radius (a disk).
    near = np.zeros(faces.max() + 1, dtype=bool)
    near[head_sub.source_ids] = dist[: len(head_sub.source_ids)] < PATCH_RADIUS
    keep = head & near[faces].any(axis=1)
    inner = {frozenset(lp.tolist()) for lp in head_sub.fill_loops}
    patch_loops = boundary_loops(faces[keep])
    fill = np.array([frozenset(lp.tolist()) in inner for lp in patch_loops])
    patch = cut_and_fill(faces, keep, fill)
    return patch, int(patch.to_output(np.array([nose_src]))[0])


def face_template_verts() -> np.ndarray:
    """(V, 3) float64 template face (neutral, adult)."""
    patch, _ = face_patch()
    return patch.apply(_template_rest()).astype(np.float64)


def face_quadruplet(
    verts: np.ndarray, faces: np.ndarray, nose: int
) -> tuple[list[str], np.ndarray]:
    """Four boundary landmarks in boundary order: the patch's corners seen from the front.

    Each corner is the boundary vertex farthest along a diagonal (±x, ±z) from the nose tip.

    Returns:
        Names and (4,) vertex ids, in the order of the boundary loop, starting at the
        upper corner on the subject's right (−x).
    """
    (loop,) = boundary_loops(faces)
    rel = verts[loop][:, [0, 2]] - verts[nose, [0, 2]]  # (Lb, 2) x-z offsets
    corners = {
        "brow.R": (-1.0, 1.0),
        "brow.L": (1.0, 1.0),
        "jaw.L": (1.0, -1.0),
        "jaw.R": (-1.0, -1.0),
    }
    pos = {n: int(np.argmax(rel @ np.asarray(d))) for n, d in corners.items()}
    start = pos["brow.R"]
    order = sorted(pos, key=lambda n: (pos[n] - start) % len(loop))
    return order, loop[[pos[n] for n in order]]


def face_part_labels(verts: np.ndarray, faces: np.ndarray, nose: int, n_source: int) -> np.ndarray:
    """4 geodesic regions (`PART_NAMES`): nose, mouth, eyes, skin.

    Args:
        verts: (V, 3) template face.
        faces: (F, 3) faces.
        nose: nose-tip vertex id.
        n_source: number of non-fill vertices (fills follow: mouth, eye, eye by height).

    Returns:
        (V,) int8; a vertex in several regions gets the one it is deepest in (distance/radius).
    """
    fills = np.arange(n_source, len(verts))
    mouth = fills[np.argmin(verts[fills, 2])]
    eyes = fills[fills != mouth]
    centres = {"nose": [nose], "mouth": [mouth], "eyes": eyes}
    rel = np.stack(
        [
            geodesic_distance(verts, faces, np.asarray(centres[n])) / REGION_RADII[n]
            for n in PART_NAMES[1:]
        ]
    )  # (3, V)
    labels = 1 + rel.argmin(axis=0)
    labels[rel.min(axis=0) >= 1.0] = 0
    return labels.astype(np.int8)
