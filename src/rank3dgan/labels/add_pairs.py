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

from rank3dgan.data.dataset import Dataset, DatasetWriter, file_sha256, load_dataset
from rank3dgan.data.errors import DatasetError
from rank3dgan.data.pairs import HOLDOUT, TRAIN, Pairs
from rank3dgan.labels.aggregate import aggregate_answers
from rank3dgan.labels.answers import Answers, AnswersError, read_answers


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
    ds, answers = _read_inputs(data, answers_path, attribute, replace)
    agg = aggregate_answers(answers)
    split = ds.mesh_split
    across_pair = split[agg.i] != split[agg.j]
    keep = (agg.label >= 0) & ~across_pair
    if not (keep & (split[agg.i] == TRAIN)).any():
        raise DatasetError(
            f"{answers_path}: its {len(answers)} answers give no ordered pair of two training "
            "meshes to train on; nothing was written"
        )
    new = Pairs(
        i=agg.i[keep],
        j=agg.j[keep],
        labels=agg.label[keep][:, None],
        split=split[agg.i[keep]].astype(np.uint8),
        flipped=np.zeros((int(keep.sum()), 1), bool),
    )
    names, units, attrs, pairs = _with_attribute(ds, attribute, new)
    report = AddedPairs(
        path=ds.path,
        attribute=attribute,
        answers=len(answers),
        train=int((new.split == TRAIN).sum()),
        holdout=int((new.split == HOLDOUT).sum()),
        unordered=int((agg.label < 0).sum()),
        across=_unused_across(answers, agg.i[across_pair], agg.j[across_pair], split),
        reliability=agg.reliability,
    )
    meta = {k: v for k, v in ds.meta.items() if k not in ("files", "content_hash")}
    n_train = int((pairs.split == TRAIN).sum())
    meta["attribute_names"], meta["attribute_units"] = names, units
    meta["counts"] = {
        **meta["counts"],
        "pairs": len(pairs),
        "pairs_train": n_train,
        "pairs_holdout": len(pairs) - n_train,
        "labels_flipped": int(pairs.flipped.sum()),
    }
    labelled = {k: v for k, v in meta.get("labelled", {}).items() if k != attribute}
    meta["labelled"] = {**labelled, attribute: _provenance(report, answers, Path(answers_path))}
    with DatasetWriter(ds.path, overwrite=True) as writer:
        writer.link_verts(ds.path / "verts.npy")
        writer.commit(
            ds.template_verts, ds.faces, attrs, ds.params, pairs, ds.mesh_split,
            ds.part_labels, meta,
        )  # fmt: skip
    return report


def _read_inputs(
    data: str | os.PathLike, answers_path: str | os.PathLike, attribute: str, replace: bool
) -> tuple[Dataset, Answers]:
    """The dataset and its live answers, every refusal made before anything is written."""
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
    if attribute in ds.attribute_names and not replace:
        raise DatasetError(
            f"{ds.path}: already ranks {attribute!r}; pass --replace to re-make its pairs from "
            "these answers, or choose another --attribute"
        )
    return ds, answers


def _unused_across(
    answers: Answers, cross_i: np.ndarray, cross_j: np.ndarray, split: np.ndarray
) -> list[str]:
    """One line per answer whose pair (among the (C,) pairs cross_i < cross_j) crosses the
    mesh split."""
    crossing = {(int(i), int(j)) for i, j in zip(cross_i, cross_j, strict=True)}
    side = {TRAIN: "train", HOLDOUT: "held out"}
    lines = []
    for k in range(len(answers)):
        a, b = int(answers.left[k]), int(answers.right[k])
        if (min(a, b), max(a, b)) in crossing:
            lines.append(
                f"row {answers.row[k]}: meshes {a} and {b} ({side[int(split[a])]} / "
                f"{side[int(split[b])]})"
            )
    return lines


def _with_attribute(
    ds: Dataset, attribute: str, new: Pairs
) -> tuple[list[str], list[str], np.ndarray, Pairs]:
    """The dataset's attribute names, units, (N, A) attributes and pairs with `attribute` last
    (its old column dropped if it was there, and the pairs that compared nothing else) and
    the `new` (Q, 1) pairs added; training pairs first, as `prepare` writes them."""
    names = list(ds.attribute_names)
    units = list(ds.meta.get("attribute_units", [""] * len(names)))
    old = ds.pairs
    labels, flipped = old.labels.astype(np.int8), old.flipped.astype(bool)
    attrs = ds.attributes.astype(np.float32)
    if attribute in names:
        col = names.index(attribute)
        labels, flipped = np.delete(labels, col, 1), np.delete(flipped, col, 1)
        attrs = np.delete(attrs, col, 1)
        del names[col], units[col]
    kept = np.flatnonzero((labels >= 0).any(axis=1)) if labels.shape[1] else np.zeros(0, int)
    width = labels.shape[1]
    pairs = Pairs(
        i=np.r_[old.i[kept], new.i].astype(np.int64),
        j=np.r_[old.j[kept], new.j].astype(np.int64),
        labels=np.block(
            [
                [labels[kept], np.full((len(kept), 1), -1, np.int8)],
                [np.full((len(new), width), -1, np.int8), new.labels],
            ]
        ).astype(np.int8),
        split=np.r_[old.split[kept], new.split].astype(np.uint8),
        flipped=np.block([[flipped[kept], np.zeros((len(kept), 1), bool)],
                          [np.zeros((len(new), width), bool), new.flipped]]),
    )  # fmt: skip
    first = np.argsort(pairs.split, kind="stable")
    pairs = Pairs(*(getattr(pairs, f)[first] for f in ("i", "j", "labels", "split", "flipped")))
    attrs = np.concatenate([attrs, np.full((len(ds), 1), np.nan, np.float32)], axis=1)
    return [*names, attribute], [*units, ""], attrs, pairs


def _provenance(report: AddedPairs, answers: Answers, path: Path) -> dict:
    """What dataset.json records under ``labelled`` for the attribute."""
    return {
        "answers_file": str(path.resolve()),
        "answers_sha256": file_sha256(path),
        "answers": len(answers),
        "answers_undone": answers.undone,
        "answer_counts": answers.counts,
        "pairs_train": report.train,
        "pairs_holdout": report.holdout,
        "pairs_unordered": report.unordered,
        "answers_across_split": len(report.across),
        "aggregation": "choix Bradley-Terry (ilsr_pairwise_dense, alpha 0.01), labellers "
        "weighted by leave-one-out reliability",
        "reliability": {k: round(float(v), 4) for k, v in report.reliability.items()},
        "added_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
