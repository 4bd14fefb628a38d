"""The editing section of ``evaluate``: how well ``edit`` and ``transfer``
carry an attribute, judged on measures independent of the model.

On held-out real meshes with known attribute values:

- **encoding**: the Spearman of the encoded r* against the true attribute, and the round trip
  ``|G(E(x)) - x|`` (mean per-vertex distance, mm);
- **transfer**: over pairs of held-out meshes from opposite ends of the attribute (each pair
  both ways), the fraction of the reference-target difference that the output carries,
  ``(m(out) - m(target)) / (m(reference) - m(target))``, on the measure that defines the
  attribute where there is one (the arm angle for raised arms) and otherwise a ridge estimate
  of the attribute fitted on the training meshes' vertices (volume is not weight: the heaviest
  held-out body can have less volume than the lightest one, when it is shorter);
- **edit --to R**: the real-data quantile that the edited mesh's measure lands at, against the
  asked (R + 1) / 2, for R in ``EDIT_TARGETS``.
"""

from __future__ import annotations

import numpy as np
import torch

from rank3dgan.evaluation.control import spearman
from rank3dgan.evaluation.estimators import RidgeEstimator
from rank3dgan.evaluation.measures import mesh_measures
from rank3dgan.trained.editing import edit_to, transfer_attribute

EDIT_TARGETS = (-0.6, 0.0, 0.6)
"""The ``edit --to`` values measured."""
DEFINING = {"raised_arms": "arm_angle"}
"""Geometric measures that define an attribute (the others are judged by ridge estimates)."""


def editing_report(model, dataset, meshes: int = 40, pairs: int = 10, edits: int = 8,
                   seed: int = 0) -> dict:  # fmt: skip
    """Encoding, transfer and edit-to figures per attribute with known values.

    Args:
        model: a TrainedModel (or a baseline model with ``encode`` and ``meshes``).
        dataset: its dataset (held-out meshes, attribute values).
        meshes: held-out meshes encoded for the Spearman and round trip.
        pairs: heavy/light pairs for transfer; each is measured both ways (2 x pairs rows).
        edits: held-out meshes edited to each of ``EDIT_TARGETS``.
        seed: picks the meshes.

    Returns:
        attribute -> {"measure", "spearman_r", "r_outside", "roundtrip_mm",
        "transfer": {"mean", "min", "max", "pairs", "fractions"}, "edit_to": {"asked",
        "landed", "mean_abs_error", "max_abs_error"}}; {} when no attribute is known.
    """
    names = list(model.attribute_names)
    truth_all = np.asarray(dataset.attributes, dtype=np.float64)
    known = [a for a in names if a in dataset.attribute_names]
    known = [
        a for a in known if np.isfinite(truth_all[:, list(dataset.attribute_names).index(a)]).all()
    ]
    if not known:
        return {}
    rng = np.random.default_rng(seed)
    train = np.flatnonzero(dataset.mesh_split == 0)
    held = np.flatnonzero(dataset.mesh_split != 0)
    real = np.asarray(dataset.verts[train], np.float32)
    cols = [list(dataset.attribute_names).index(a) for a in known]
    ridge = RidgeEstimator.fit(real, truth_all[train][:, cols], known)
    s = dataset.structure
    landmarks = dict(zip(s.landmark_names, s.landmarks, strict=True))
    closed = s.kind == "sphere"

    def measure(verts: np.ndarray, a: str) -> np.ndarray:
        geo = mesh_measures(verts, dataset.faces, closed, landmarks=landmarks)
        m = DEFINING.get(a)
        return geo[m] if m in geo else ridge.predict(verts)[:, known.index(a)]

    pick = np.sort(rng.choice(held, min(meshes, len(held)), replace=False))
    x = torch.from_numpy(np.array(dataset.verts[pick], np.float32))
    z, r = model.encode(x)
    rec = model.meshes(z, r).cpu().numpy() if hasattr(model, "meshes") else None
    roundtrip = float(np.linalg.norm(rec - x.numpy(), axis=-1).mean() * 1000)
    out = {}
    for a in known:
        q, c = names.index(a), list(dataset.attribute_names).index(a)
        truth = truth_all[:, c]
        row: dict = {"measure": DEFINING.get(a, f"ridge {a}"), "roundtrip_mm": roundtrip}
        rq = r[:, q].cpu().numpy()
        row["spearman_r"] = spearman(rq, truth[pick])
        row["r_outside"] = float(np.mean(np.abs(rq) > 1))
        if DEFINING.get(a) not in mesh_measures(real[:2], dataset.faces, closed,
                                                 landmarks=landmarks):  # fmt: skip
            row["measure"] = f"ridge {a}"
        real_m = np.sort(measure(real, a))
        # Transfer: the heaviest and lightest held-out meshes, paired, both ways.
        order = held[np.argsort(truth[held])]
        k = min(pairs, len(order) // 2)
        fractions = []
        for lo, hi in zip(order[:k], order[::-1][:k], strict=True):
            for ref, tgt in ((hi, lo), (lo, hi)):
                v_ref = torch.from_numpy(np.array(dataset.verts[ref], np.float32))
                v_tgt = torch.from_numpy(np.array(dataset.verts[tgt], np.float32))
                v_out, _ = transfer_attribute(model, v_ref, v_tgt, q)
                m = measure(np.stack([v_ref.numpy(), v_tgt.numpy(), v_out.cpu().numpy()]), a)
                fractions.append(float((m[2] - m[1]) / (m[0] - m[1])))
        fr = np.asarray(fractions)
        row["transfer"] = {"mean": float(fr.mean()), "min": float(fr.min()),
                           "max": float(fr.max()), "pairs": len(fr),
                           "fractions": fr.tolist()}  # fmt: skip
        # Edit to R: where the edited mesh's measure sits among the real training meshes.
        chosen = pick[:edits]
        asked, landed = [], []
        for to in EDIT_TARGETS:
            for i in chosen:
                v = torch.from_numpy(np.array(dataset.verts[i], np.float32))
                v_out, _ = edit_to(model, v, q, to)
                value = measure(v_out[None].cpu().numpy(), a)[0]
                landed.append(float(np.searchsorted(real_m, value) / len(real_m)))
                asked.append((to + 1) / 2)
        err = np.abs(np.asarray(landed) - np.asarray(asked))
        row["edit_to"] = {"asked": asked, "landed": landed, "mean_abs_error": float(err.mean()),
                          "max_abs_error": float(err.max())}  # fmt: skip
        out[a] = row
    return out
