"""The ranking section of ``evaluate`` (docs/evaluation.md): the model's rank scores on the
dataset's held-out labelled pairs, per attribute and binned by attribute gap."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.config import EvalConfig
from rank3dgan.evaluation.ranking import ranking_accuracy


def ranking_report(model: Any, ds: Any, cfg: EvalConfig) -> dict | None:
    """Ranking accuracy of the model's scores on the held-out pairs.

    Args:
        model: a loaded ``TrainedModel``.
        ds: its dataset (pairs with ``split == 1`` are held out).
        cfg: sizes (``batch``, ``gap_bins``).

    Returns:
        None for a model without attributes; else per attribute ``ranking_accuracy``'s dict
        (or a note where the dataset lacks it) and ``mean`` over them, or a note when the
        dataset has no held-out pairs.
    """
    if model.num_attributes == 0:
        return None
    p = ds.pairs
    out: dict[str, Any] = {}
    held = p.split == 1
    used = np.unique(np.r_[p.i[held], p.j[held]])
    if len(used) == 0:
        return {"note": "the dataset has no held-out pairs"}
    verts = np.asarray(ds.verts[used], np.float32)
    scores = np.concatenate(
        [
            model.rank(torch.from_numpy(verts[s : s + cfg.batch])).cpu().numpy()
            for s in range(0, len(verts), cfg.batch)
        ]
    )  # (U, A) fmt: skip
    where = {int(m): q for q, m in enumerate(used)}
    qi = np.array([where[int(x)] for x in p.i[held]])
    qj = np.array([where[int(x)] for x in p.j[held]])
    for a, name in enumerate(model.attribute_names):
        if name not in ds.attribute_names:
            out[name] = {"accuracy": None, "note": "attribute not in the dataset"}
            continue
        col = ds.attribute_names.index(name)
        truth = ds.attributes[:, col]
        gaps = np.abs(truth[p.i[held]] - truth[p.j[held]])
        out[name] = ranking_accuracy(
            scores[qi, a], scores[qj, a], p.labels[held, col], gaps, cfg.gap_bins
        )
    accs = [v["accuracy"] for v in out.values() if v.get("accuracy") is not None]
    out["mean"] = float(np.mean(accs)) if accs else None
    return out
