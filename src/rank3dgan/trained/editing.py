"""Encoding, editing and transfer on the real data's quantile scale.

With a scorer (:mod:`rank3dgan.trained.scorer`) and a quantile calibration, a mesh's r* is
read from what it is, not from what the inversion of G happens to settle on: r* is the mesh's
position ``2 F(s(x)) - 1`` on the real data's scale, G's r is fixed there, and only z is fitted
to the mesh. Editing to R and transfer then search G's r for the sample whose score is the one
asked for (the real quantile (R + 1) / 2, or the reference's own score): a 1-D search, since
the score of G(z, r) rises with r.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from rank3dgan.trained.calibration import crossing
from rank3dgan.trained.scorer import quantile_of_user


def fit_latent(model, verts: Tensor, z: Tensor, r_model: Tensor, steps: int) -> Tensor:
    """Adam on z alone for ||G(z, r) - verts||^2 with G's r held at ``r_model``.

    Args:
        model: the TrainedModel.
        verts: (B, V, 3) target meshes.
        z: (B, latent_dim) first estimate (the encoder's).
        r_model: (B, A) G's r.
        steps: Adam steps.

    Returns:
        z (B, latent_dim).
    """
    return model._refine(verts, z, r_model, steps, fit_r=False)[0]


@torch.no_grad()
def r_for_score(
    model, z: Tensor, r: Tensor, column: int, level: Tensor, points: int = 41
) -> Tensor:
    """The user's r of ``column`` at which the scorer's score of G(z, r) reaches ``level``.

    Args:
        model: the TrainedModel (with a scorer and a calibration).
        z: (B, latent_dim).
        r: (B, A) user r; the other columns are kept.
        column: the attribute searched.
        level: (B,) target scores.
        points: grid points over G's trained range [-1, 1].

    Returns:
        (B,) user r; beyond [-1, 1] when the level lies past the slider's ends (G's r itself
        stays in [-1, 1]: at its ends when the level cannot be reached).
    """
    t = np.linspace(-1.0, 1.0, points)
    r_model = model.calibration.to_model(r)
    out = torch.empty(len(z))
    for b in range(len(z)):
        grid = r_model[b : b + 1].repeat(points, 1)
        grid[:, column] = torch.from_numpy(t).to(grid)
        scores = model.scorer.score(model.generator_meshes(z[b : b + 1].expand(points, -1), grid))
        curve = scores[:, column].cpu().numpy()
        target = float(level[b])
        found = crossing(t, curve, target, "low")
        grid_r = r_model[b : b + 1].clone()
        grid_r[0, column] = found
        out[b] = model.calibration.to_user(grid_r)[0, column]
    return out


def _scored(model) -> bool:
    return bool(getattr(model, "on_quantile_scale", False))


@torch.no_grad()
def edit_to(
    model, verts: Tensor, column: int, to: float, encoded: tuple[Tensor, Tensor] | None = None
) -> tuple[Tensor, dict]:
    """One mesh with one attribute set to ``to`` on the user's scale.

    On the quantile scale the output is the sample of the mesh's z* whose score sits at the
    real data's quantile ``quantile_of_user(to)`` (within 0.04 of (to + 1) / 2); otherwise
    G(z*, r*) with r*'s column replaced by ``to``.

    Args:
        model: a TrainedModel or a baseline model (``encode`` and ``meshes`` on the user's r).
        verts: (V, 3) the input mesh.
        column: the attribute.
        to: the value asked, in [-1, 1].
        encoded: the mesh's (z*, r*) when already encoded, (1, latent_dim) and (1, A).

    Returns:
        The edited mesh (V, 3) and ``{"r_encoded", "r_encoded_all", "r_applied"}`` (+
        ``"position_before", "position_after"`` on the quantile scale).
    """
    z, r = model.encode(verts[None]) if encoded is None else encoded
    info = {"r_encoded": float(r[0, column]), "r_encoded_all": r[0].tolist()}
    applied = r.clone()
    applied[0, column] = to
    if _scored(model):
        quantile = torch.full((1, r.shape[1]), float(quantile_of_user(to)))
        level = model.scorer.level(quantile)[:, column]
        applied[0, column] = r_for_score(model, z, r, column, level)[0]
    out = model.meshes(z, applied)[0]
    info["r_applied"] = float(applied[0, column])
    if _scored(model):
        info["position_before"] = float(model.scorer.position(verts[None])[0, column])
        info["position_after"] = float(model.scorer.position(out[None])[0, column])
    return out, info


@torch.no_grad()
def transfer_attribute(
    model, reference: Tensor, target: Tensor, column: int
) -> tuple[Tensor, dict]:
    """The target mesh with the reference mesh's value of one attribute.

    On the quantile scale: the sample of the target's z* whose score equals the reference's
    score; otherwise G(z*_target, r) with r's column set to the reference's r*, clipped to
    [-1, 1].

    Args:
        model: a TrainedModel or a baseline model.
        reference, target: (V, 3) meshes.
        column: the attribute.

    Returns:
        The output mesh (V, 3) and ``{"r_reference", "r_target", "r_applied"}`` (+ the three
        measured positions on the quantile scale).
    """
    _, r_ref = model.encode(reference[None])
    z, r_tgt = model.encode(target[None])
    applied = r_tgt.clone()
    applied[0, column] = float(np.clip(float(r_ref[0, column]), -1.0, 1.0))
    if _scored(model):
        level = model.scorer.score(reference[None])[:, column]
        applied[0, column] = r_for_score(model, z, r_tgt, column, level)[0]
    out = model.meshes(z, applied)[0]
    info = {
        "r_reference": float(r_ref[0, column]),
        "r_target": float(r_tgt[0, column]),
        "r_applied": float(applied[0, column]),
    }
    if _scored(model):
        pos = model.scorer.position(torch.stack((reference, target, out)))[:, column]
        info.update(position_reference=float(pos[0]), position_target=float(pos[1]),
                    position_output=float(pos[2]))  # fmt: skip
    return out, info
