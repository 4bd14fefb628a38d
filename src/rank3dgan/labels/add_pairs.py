"""``rank3dgan pairs add``: make an attribute from people's answers a ranked attribute of an
existing dataset directory, without preparing its meshes again.

The answers (`rank3dgan.labels.answers`) are combined by `aggregate_answers` into one label
per compared pair. Pairs keep the dataset's mesh split: two training meshes make a training
pair, two held-out meshes a held-out one (``rank3dgan label`` only asks such pairs). A pair
across the split would leak a held-out mesh into training: it is not used, and the report
names every answer behind it, with its row. The attribute gets a NaN ground-truth column
(nothing measures it) and the pairs' labels a new column; every other file is kept (the
meshes hard-linked, not copied) and the directory is replaced atomically.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rank3dgan.data.dataset import DatasetWriter, file_sha256, load_dataset
from rank3dgan.data.errors import DatasetError
from rank3dgan.data.pairs import HOLDOUT, TRAIN, Pairs
from rank3dgan.labels.aggregate import aggregate_answers
from rank3dgan.labels.answers import AnswersError, read_answers


@dataclass(frozen=True)
class AddedPairs:
    """What `add_answer_pairs` did."""

    path: Path
    attribute: str
    answers: int
    """Live answers read."""
    train: int
    """Training pairs written."""
    holdout: int
    """Held-out pairs written."""
    unordered: int
    """Compared pairs left without an order ("about the same", or only "can't tell")."""
    across: list[str] = field(default_factory=list)
    """One line per answer not used because its pair crosses the mesh split."""
    reliability: dict[str, float] = field(default_factory=dict)

    def summary(self) -> str:
        lines = [
            f"{self.path}: attribute {self.attribute!r} from {self.answers} answers: "
            f"{self.train} training pairs, {self.holdout} held-out pairs",
        ]
        if self.unordered:
            lines.append(
                f"  {self.unordered} compared pairs have no order (answered 'about the same' or "
                "'can't tell'): kept in the answers file, not trained on"
            )
        if self.across:
            lines.append(f"  {len(self.across)} answers not used (their pair crosses the split):")
            lines += [f"    {line}" for line in self.across]
        if len(self.reliability) > 1:
            shown = ", ".join(f"{k} {v:.2f}" for k, v in sorted(self.reliability.items()))
            lines.append(f"  labeller reliability: {shown}")
        return "\n".join(lines)


def _is_word(name: str) -> bool:
    return bool(name) and all(c.isalnum() or c in "_-" for c in name)


def add_answer_pairs(
    data: str | os.PathLike,
    answers_path: str | os.PathLike,
    attribute: str,
    replace: bool = False,
) -> AddedPairs:
    """Add (or with `replace`, re-make) a ranked attribute of a dataset from answers.

    Args:
        data: the dataset directory.
        answers_path: the answers CSV (``rank3dgan label``'s, or hand-written with columns
            left, right, answer).
        attribute: the attribute's name.
        replace: the dataset already ranks `attribute`: replace its pairs (else refused).

    Returns:
        What was written.

    Raises:
        DatasetError: a malformed answers file (its row named), an attribute of that name
            already there, or answers that give no pair to train on. Nothing is written then.
    """
    if not _is_word(attribute):
        raise DatasetError(f"attribute name {attribute!r} must be a word (letters, digits, _, -)")
    ds = load_dataset(data)
    try:
        answers = read_answers(answers_path, len(ds))
    except AnswersError as e:
        raise DatasetError(f"{e}; nothing was written") from None
    other = sorted({a for a in answers.attribute if a and a != attribute})
    if other:
        raise DatasetError(
            f"{answers_path}: holds answers about {other}, not {attribute!r}; nothing was written"
        )
    if len(answers) == 0:
        raise DatasetError(f"{answers_path}: no answers (after undos); nothing was written")
    names = list(ds.attribute_names)
    if attribute in names and not replace:
        raise DatasetError(
            f"{ds.path}: already ranks {attribute!r}; pass --replace to re-make its pairs from "
            "these answers, or choose another --attribute"
        )

    agg = aggregate_answers(answers)
    split = ds.mesh_split
    side_i, side_j = split[agg.i], split[agg.j]
    across_pair = side_i != side_j
    ordered = agg.label >= 0
    across = []
    if across_pair.any():
        crossing = {
            (int(i), int(j)) for i, j in zip(agg.i[across_pair], agg.j[across_pair], strict=True)
        }
        for k in range(len(answers)):
            key = (
                int(min(answers.left[k], answers.right[k])),
                int(max(answers.left[k], answers.right[k])),
            )
            if key in crossing:
                across.append(
                    f"row {answers.row[k]}: meshes {answers.left[k]} and {answers.right[k]} "
                    f"({'train' if split[answers.left[k]] == TRAIN else 'held out'} / "
                    f"{'train' if split[answers.right[k]] == TRAIN else 'held out'})"
                )
    keep = ordered & ~across_pair
    if not (keep & (side_i == TRAIN)).any():
        raise DatasetError(
            f"{answers_path}: its {len(answers)} answers give no ordered pair of two training "
            "meshes to train on; nothing was written"
        )

    # Old pairs: drop the attribute's column if it is being replaced, and rows left empty.
    old = ds.pairs
    labels = old.labels.astype(np.int8)
    flipped = old.flipped.astype(bool)
    attrs = ds.attributes.astype(np.float32)
    units = list(ds.meta.get("attribute_units", [""] * len(names)))
    if attribute in names:
        col = names.index(attribute)
        labels, flipped = np.delete(labels, col, 1), np.delete(flipped, col, 1)
        attrs = np.delete(attrs, col, 1)
        del names[col], units[col]
    rows = (labels >= 0).any(axis=1) if labels.shape[1] else np.zeros(len(old), bool)
    order = np.argsort(np.where(old.split[rows] == TRAIN, 0, 1), kind="stable")
    idx = np.flatnonzero(rows)[order]

    new_split = split[agg.i[keep]].astype(np.uint8)
    new_order = np.argsort(new_split, kind="stable")
    ni, nj = agg.i[keep][new_order], agg.j[keep][new_order]
    ns, nl = new_split[new_order], agg.label[keep][new_order]
    a_old = labels.shape[1]
    pairs = Pairs(
        i=np.r_[old.i[idx], ni].astype(np.int64),
        j=np.r_[old.j[idx], nj].astype(np.int64),
        labels=np.block(
            [
                [labels[idx], np.full((len(idx), 1), -1, np.int8)],
                [np.full((len(ni), a_old), -1, np.int8), nl[:, None]],
            ]
        ).astype(np.int8),
        split=np.r_[old.split[idx], ns].astype(np.uint8),
        flipped=np.block(
            [[flipped[idx], np.zeros((len(idx), 1), bool)], [np.zeros((len(ni), a_old + 1), bool)]]
        ),
    )
    # Training pairs first, as `prepare` writes them.
    first = np.argsort(pairs.split, kind="stable")
    pairs = Pairs(*(getattr(pairs, f)[first] for f in ("i", "j", "labels", "split", "flipped")))
    names.append(attribute)
    units.append("")
    attrs = np.concatenate([attrs, np.full((len(ds), 1), np.nan, np.float32)], axis=1)

    meta = {k: v for k, v in ds.meta.items() if k not in ("files", "content_hash")}
    n_train = int((pairs.split == TRAIN).sum())
    meta["attribute_names"] = names
    meta["attribute_units"] = units
    meta["counts"] = {
        **meta["counts"],
        "pairs": len(pairs),
        "pairs_train": n_train,
        "pairs_holdout": len(pairs) - n_train,
        "labels_flipped": int(pairs.flipped.sum()),
    }
    answers_file = Path(answers_path)
    meta.setdefault("labelled", {})
    meta["labelled"] = {
        **{k: v for k, v in meta["labelled"].items() if k != attribute},
        attribute: {
            "answers_file": str(answers_file.resolve()),
            "answers_sha256": file_sha256(answers_file),
            "answers": len(answers),
            "answers_undone": answers.undone,
            "answer_counts": answers.counts,
            "pairs_train": int((ns == TRAIN).sum()),
            "pairs_holdout": int((ns == HOLDOUT).sum()),
            "pairs_unordered": int((~ordered).sum()),
            "answers_across_split": len(across),
            "aggregation": "choix Bradley-Terry (ilsr_pairwise_dense, alpha 0.01), labellers "
            "weighted by leave-one-out reliability",
            "reliability": agree_round(agg.reliability),
            "added_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        },
    }
    with DatasetWriter(ds.path, overwrite=True) as writer:
        writer.link_verts(ds.path / "verts.npy")
        writer.commit(
            ds.template_verts, ds.faces, attrs, ds.params, pairs, ds.mesh_split,
            ds.part_labels, meta,
        )  # fmt: skip
    return AddedPairs(
        path=ds.path,
        attribute=attribute,
        answers=len(answers),
        train=int((ns == TRAIN).sum()),
        holdout=int((ns == HOLDOUT).sum()),
        unordered=int((~ordered).sum()),
        across=across,
        reliability=agg.reliability,
    )


def agree_round(reliability: dict[str, float]) -> dict[str, float]:
    """Reliabilities rounded for dataset.json."""
    return {k: round(float(v), 4) for k, v in reliability.items()}
