"""anny bodies: the closed genus-0 template meshes, part labels, phenotype sampling, arm poses.

Facts used here were measured on anny 0.6.2: vertices 0..13347 of topology ``anny`` form a closed
genus-0 body; its mouth and eye sockets are inward pockets that every chart crushes, so their faces
are dropped and the three loops closed with centroid fans (12,411 V). The lite topology
``notoes_collapse10pc`` (1,229 V) has the same pockets but anny's face segmentation fails on it,
so its pocket faces are found geometrically (`lite_pocket_faces`) and filled the same way (1,155 V).
"""

from __future__ import annotations

import functools

import numpy as np

from rank3dgan.data import anny_model
from rank3dgan.data.errors import SourceError
from rank3dgan.data.meshops import Submesh, boundary_loops, cut_and_fill
from rank3dgan.data.sampling import sample_ranked, scale

BODY_VERTS = 13348  # vertices 0..13347 of topology "anny" are the body (no eyes, no tongue)
POCKETS = ("mouth_cavity", "eye_cavity.L", "eye_cavity.R")
PHENOTYPES = ("gender", "age", "muscle", "weight", "height", "proportions")
PART_NAMES = ("head", "torso", "arm.L", "arm.R", "hand.L", "hand.R", "leg.L", "leg.R")
TEMPLATE_PHENOTYPES = {"gender": 0.5, "age": 0.8, "muscle": 0.5, "weight": 0.5, "height": 0.5}

# Ranges of the phenotypes: a ranked attribute takes the ends of RANKED (sampling.py); any other
# phenotype is uniform in FREE. Adults are age 0.75-0.9 (0.5 is a 13-year-old).
RANKED = {
    "gender": (0.0, 1.0),
    "age": (0.75, 0.9),
    "muscle": (0.0, 1.0),
    "weight": (0.0, 1.0),
    "height": (0.0, 1.0),
}
FREE = {
    "gender": (0.0, 1.0),
    "age": (0.75, 0.9),
    "muscle": (0.0, 1.0),
    "weight": (0.0, 1.0),
    "height": (0.2, 0.8),
    "proportions": (0.0, 1.0),
}
# Weight interacts with muscle: at muscle 0.5 weight moves volume 65->81 L only, at muscle 0
# 57->151 L. When weight is ranked and muscle is not, keep muscle low so weight shows.
FREE_MUSCLE_WHEN_WEIGHT = (0.0, 0.5)


@functools.cache
def filled_body_submesh() -> Submesh:
    """The pocket-filled body on topology ``anny``: 12,411 V, 24,818 F, closed, genus 0."""
    from anny.face_segmentation import get_face_segmentation_mask

    model = anny_model.load_model(anny_model.FULL)
    faces = model.faces.numpy().astype(np.int64)
    pockets = get_face_segmentation_mask(model, list(POCKETS)).numpy()
    keep = ~pockets & (faces < BODY_VERTS).all(axis=1)
    sub = cut_and_fill(faces, keep, np.ones(3, dtype=bool))
    return sub


@functools.cache
def lite_pocket_faces() -> np.ndarray:
    """The faces of the lite body's mouth and eye pockets.

    anny's ``get_face_segmentation_mask`` fails on ``notoes_collapse10pc`` (a NoneType error),
    so the lite faces are classified geometrically: in the template rest shape, a lite face is a
    pocket face when the full body's face nearest to its centroid is a pocket face. The lite
    vertices lie 10-37 mm from the full mesh, but the pockets are deep and the lite pocket faces
    lie within 7.5 mm of a full pocket face (measured), so the rim is unambiguous.

    Returns:
        (F,) bool over the lite faces: 172 of 2,454, forming 3 holes (mouth 12 edges, eyes 6 + 6).
    """
    from anny.face_segmentation import get_face_segmentation_mask
    from scipy.spatial import cKDTree

    full = anny_model.load_model(anny_model.FULL)
    lite = anny_model.load_model(anny_model.LITE)
    shape = phenotype_matrix(TEMPLATE_PHENOTYPES, 1)
    full_verts = anny_model.rest_vertices(full, shape)[0].astype(np.float64)
    lite_verts = anny_model.rest_vertices(lite, shape)[0].astype(np.float64)
    full_faces = full.faces.numpy().astype(np.int64)
    lite_faces = lite.faces.numpy().astype(np.int64)
    body = np.flatnonzero((full_faces < BODY_VERTS).all(axis=1))
    pockets = get_face_segmentation_mask(full, list(POCKETS)).numpy()[body]  # (Fb,)
    tree = cKDTree(full_verts[full_faces[body]].mean(axis=1))
    _, nearest = tree.query(lite_verts[lite_faces].mean(axis=1))
    return pockets[nearest]


@functools.cache
def lite_submesh() -> Submesh:
    """The lite body ``notoes_collapse10pc`` with its pockets filled: 1,155 V, 2,306 F, genus 0.

    Raises:
        SourceError: the pocket faces do not leave exactly 3 holes (another anny version).
        MeshError: the filled mesh is not a closed manifold genus-0 surface.
    """
    from rank3dgan.geometry.mesh import validate_mesh

    model = anny_model.load_model(anny_model.LITE)
    faces = model.faces.numpy().astype(np.int64)
    keep = ~lite_pocket_faces()
    n_loops = len(boundary_loops(faces[keep]))
    if n_loops != len(POCKETS):
        raise SourceError(
            f"the lite body's pocket faces leave {n_loops} holes, expected {len(POCKETS)}: "
            "the installed anny is not 0.6.2 (pip install anny==0.6.2)"
        )
    sub = cut_and_fill(faces, keep, np.ones(n_loops, dtype=bool))
    shape = phenotype_matrix(TEMPLATE_PHENOTYPES, 1)
    verts = sub.apply(anny_model.rest_vertices(model, shape)[0].astype(np.float64))
    validate_mesh(verts, sub.faces, "sphere", name="anny lite body (pockets filled)")
    return sub


def body_submesh(lite: bool) -> tuple[str, Submesh]:
    """(topology, submesh) of the full or lite body."""
    if lite:
        return anny_model.LITE, lite_submesh()
    return anny_model.FULL, filled_body_submesh()


def phenotype_matrix(values: dict[str, np.ndarray | float], n: int) -> np.ndarray:
    """(N, 6) phenotype matrix in `PHENOTYPES` order; missing ones at 0.5."""
    out = np.full((n, len(PHENOTYPES)), 0.5)
    for k, v in values.items():
        out[:, PHENOTYPES.index(k)] = v
    return out


def sample_phenotypes(
    rng: np.random.Generator, ends: np.ndarray, ranked: tuple[str, ...], spread: str = "ends"
) -> np.ndarray:
    """Adult phenotypes with the ranked ones at the ends of their ranges (or over them).

    Args:
        ends: (N, A) int8 ends of the ranked phenotypes (sampling.sample_ends).
        ranked: (A,) ranked phenotype names (a subset of `RANKED`).
        spread: ``"ends"`` or ``"range"`` (`sampling.sample_ranked`).

    Returns:
        (N, 6) phenotypes in `PHENOTYPES` order.
    """
    n = len(ends)
    out = np.empty((n, len(PHENOTYPES)))
    for k, name in enumerate(PHENOTYPES):
        lo, hi = FREE[name]
        if name == "muscle" and "weight" in ranked and "muscle" not in ranked:
            lo, hi = FREE_MUSCLE_WHEN_WEIGHT
        out[:, k] = rng.uniform(lo, hi, n)
    t = sample_ranked(rng, ends, spread)
    for a, name in enumerate(ranked):
        out[:, PHENOTYPES.index(name)] = scale(t[:, a], *RANKED[name])
    return out


def part_labels(topology: str, sub: Submesh) -> np.ndarray:
    """Body part per vertex by its dominant skinning bone (8 labels, `PART_NAMES`).

    Returns:
        (V,) int8; a fill vertex takes the most common label of its loop.
    """
    model = anny_model.load_model(topology)
    weights = model.vertex_bone_weights.numpy()
    bones = model.vertex_bone_indices.numpy()
    names = list(model.bone_labels)
    part_of_bone = np.array([PART_NAMES.index(_bone_part(b)) for b in names], dtype=np.int8)
    dominant = bones[np.arange(len(bones)), weights.argmax(axis=1)]
    labels = part_of_bone[dominant]
    fills = [
        np.bincount(labels[loop], minlength=len(PART_NAMES)).argmax() for loop in sub.fill_loops
    ]
    return np.concatenate([labels[sub.source_ids], np.asarray(fills, dtype=np.int8)])


def _bone_part(bone: str) -> str:
    side = ".L" if bone.endswith(".L") else ".R"
    if bone.startswith(("neck", "head", "eye")):
        return "head"
    if bone.startswith(("wrist", "finger", "metacarpal")):
        return "hand" + side
    if bone.startswith(("shoulder01", "upperarm", "lowerarm")):
        return "arm" + side
    if bone.startswith(("upperleg", "lowerleg", "foot", "toe")):
        return "leg" + side
    return "torso"


# --- arm poses -------------------------------------------------------------------------------

ARM_BONES = ("upperarm01.L", "upperarm01.R")
_ARM_CHAIN = ("clavicle", "shoulder", "upperarm", "lowerarm", "wrist", "finger", "metacarpal")


def posed_vertices(
    model, phenotypes: np.ndarray, raise_deg: np.ndarray, batch: int = 256
) -> np.ndarray:
    """Bodies with both arms raised from the A-pose, in the rest pose's frame.

    The arm is rotated about the upper-arm bone's local y axis (−θ on the left, +θ on the
    right; θ = 45° gives the T-pose). anny's posed output is root-relative, so it is shifted
    back by the mean offset of the vertices no arm bone moves (~17 cm in z).

    Args:
        model: anny model (`anny_model.load_model`).
        phenotypes: (B, 6) in `PHENOTYPES` order.
        raise_deg: (B, 2) raise angles of the left and right arm in degrees.

    Returns:
        (B, Vs, 3) float32 positions in metres.
    """
    import roma
    import torch

    names = list(model.bone_labels)
    weights = model.vertex_bone_weights.numpy()
    arm = np.isin(
        model.vertex_bone_indices.numpy(),
        [k for k, b in enumerate(names) if b.startswith(_ARM_CHAIN)],
    )
    still = (weights * arm).sum(axis=1) < 1e-6  # (Vs,) vertices no arm bone moves
    n_face = len(model.facial_action_labels)
    out = np.empty((len(phenotypes), model.template_vertices.shape[0], 3), dtype=np.float32)
    with torch.no_grad():
        for s in range(0, len(phenotypes), batch):
            p = torch.as_tensor(phenotypes[s : s + batch], dtype=torch.float32)
            th = torch.as_tensor(raise_deg[s : s + batch], dtype=torch.float32)
            pose = {}
            for side, bone in enumerate(ARM_BONES):
                sign = -1.0 if side == 0 else 1.0
                rot = roma.euler_to_rotmat("y", sign * th[:, side : side + 1], degrees=True)
                mat = torch.eye(4).repeat(len(p), 1, 1)
                mat[:, :3, :3] = rot.to(torch.float32)
                pose[bone] = mat
            facial = torch.zeros((len(p), n_face)) if n_face else None
            res = model(pose_parameters=pose, phenotype_kwargs=p, facial_actions=facial)
            v = res["vertices"].numpy()
            offset = (res["rest_vertices"].numpy() - v)[:, still].mean(axis=1, keepdims=True)
            out[s : s + len(p)] = v + offset
    return out


def raised_arms_angle(verts: np.ndarray, hand_tips: tuple[int, int], neck: int) -> np.ndarray:
    """The raised-arms attribute, defined like the paper's bird "lifted wings".

    The angle at the neck vertex subtended by the two hand tips, seen from the front (x-z plane)
    and measured through the body's lower side: each hand's angle from straight down,
    atan2(|dx|, −dz), summed over both hands. It equals the plain angle between the two hand
    tips while the hands are below the neck and keeps growing once they pass above it.

    Args:
        verts: (B, V, 3) meshes.
        hand_tips: vertex ids of the left and right middle-finger tips.
        neck: vertex id of the neck.

    Returns:
        (B,) angles in degrees, in [0, 360].
    """
    d = verts[:, list(hand_tips), :] - verts[:, [neck], :]  # (B, 2, 3)
    phi = np.arctan2(np.abs(d[..., 0]), -d[..., 2])  # (B, 2) from straight down
    return np.degrees(phi.sum(axis=1))
