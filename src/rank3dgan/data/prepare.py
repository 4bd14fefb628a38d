"""``prepare_dataset``: sample a source, make pairs, write a dataset directory atomically."""

from __future__ import annotations

import datetime
import os
import platform
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import rank3dgan
from rank3dgan.data.dataset import FORMAT, VERSION, Dataset, DatasetWriter, load_dataset
from rank3dgan.data.errors import DatasetError, DatasetWarning, SourceError
from rank3dgan.data.pair_split import crossing, dropped_answers_message, split_meshes_for_pairs
from rank3dgan.data.pairs import TRAIN, Pairs, make_pairs, split_given_pairs, split_meshes
from rank3dgan.data.registry import get_source
from rank3dgan.data.source import MeshSource, Samples, Template

# (meshes, pairs) as in the paper's Table 1 (bodies 15,000 / 5,000; faces 5,000 / 5,000).
DEFAULT_COUNTS = {
    "anny-body": (15000, 5000),
    "anny-body-lite": (15000, 5000),
    "anny-face": (5000, 5000),
    "anny-arms": (5000, 5000),
}
DEFAULT_ATTRIBUTES = {"anny-face": ("happy",), "anny-arms": ("raised_arms",)}


def prepare_dataset(
    source: str | MeshSource,
    out_dir: str | os.PathLike,
    n_meshes: int | None = None,
    n_pairs: int | None = None,
    attributes: tuple[str, ...] | list[str] | None = None,
    holdout: float = 0.1,
    label_noise: float = 0.0,
    seed: int = 0,
    chart_size: int | None = None,
    source_options: dict[str, Any] | None = None,
    overwrite: bool = False,
    batch: int = 512,
    progress: Callable[[int, int], None] | None = None,
    pair_gap: float | None = None,
) -> Dataset:
    """Build a dataset directory from a mesh source.

    Args:
        source: a registered name (``anny-body``, ``anny-body-lite``, ``anny-face``,
            ``anny-arms``, ``folder``, ``pca-npz``, ``bfm2009``, ``bfm2017``) or a source object.
        out_dir: the directory to create (written to a temporary sibling, then renamed).
        n_meshes: N (default per source, see `DEFAULT_COUNTS`; a folder uses all its meshes).
        n_pairs: P (default per source; a folder uses all its CSV rows).
        attributes: ranked attributes (default: the source's first; a folder: all in its CSV).
        holdout: fraction of meshes, and of pairs, held out (pairs only among held-out meshes).
            With a source's own pairs (a folder's CSV) the held-out meshes are chosen to cut
            as few answers as possible (`split_meshes_for_pairs`); a `DatasetWarning` names
            every answer dropped for crossing the split.
        label_noise: fraction of the training labels flipped.
        seed: seeds every random draw (same seed, same dataset, bit for bit).
        chart_size: chart resolution recorded for training (default per source).
        source_options: keyword options of the source (e.g. ``{"path": DIR}`` for folder).
        overwrite: replace an existing `out_dir`.
        batch: meshes generated per step.
        progress: called as progress(done, total) after each batch.
        pair_gap: draw the pairs over the whole range, the two meshes at least this far apart
            in the attribute's quantiles (in (0, 0.5]; `sample_range_pairs`); None: from
            opposite ends. Sources with their own pairs (a folder's CSV) refuse it.

    Returns:
        The written dataset, loaded and validated.
    """
    src, name, n_meshes, n_pairs, attributes = _resolve_source(
        source, source_options, n_meshes, n_pairs, attributes, pair_gap
    )
    seeds = np.random.SeedSequence(seed).spawn(3)
    rng_sample, rng_split, rng_pairs = (np.random.default_rng(s) for s in seeds)
    template = src.template()
    samples = src.sample(n_meshes, attributes, rng_sample)
    n = len(samples.params)
    attr = samples.attributes.copy()

    with DatasetWriter(out_dir, overwrite=overwrite) as writer:
        _write_meshes(writer, src, name, samples, attr, len(template.verts), batch, progress)

        dropped = 0
        if samples.pairs is not None:
            if pair_gap is not None:
                raise SourceError(
                    f"source {name} brings its own comparisons; drop the pair gap (--pair-gap)"
                )
            # called from here, not from a helper: its warning's stacklevel names our caller
            mesh_split, pairs, dropped = _split_own_pairs(
                samples, n, n_pairs, holdout, label_noise, rng_split, rng_pairs
            )
        else:
            mesh_split = split_meshes(n, holdout, rng_split)
            pairs = make_pairs(
                samples.ends,
                attr,
                mesh_split,
                n_pairs,
                holdout,
                label_noise,
                rng_pairs,
                min_gap=pair_gap,
            )

        meta = _metadata(
            name, source_options, samples, template, pairs, mesh_split, dropped,
            seed=seed, holdout=holdout, label_noise=label_noise, pair_gap=pair_gap,
            chart_size=chart_size,
        )  # fmt: skip
        path = writer.commit(
            template.verts, template.faces, attr, samples.params, pairs, mesh_split,
            template.part_labels, meta,
        )  # fmt: skip
    return load_dataset(path)


def _resolve_source(
    source: str | MeshSource,
    source_options: dict[str, Any] | None,
    n_meshes: int | None,
    n_pairs: int | None,
    attributes: tuple[str, ...] | list[str] | None,
    pair_gap: float | None,
) -> tuple[MeshSource, str, int | None, int | None, tuple[str, ...]]:
    """The source object, its name, and the counts and attributes with their defaults filled in.

    Raises:
        SourceError: fewer than 2 meshes, a negative number of pairs, a pair gap outside (0, 0.5].
    """
    if isinstance(source, str):
        name = source
        src = get_source(source, **(source_options or {}))
    else:
        src, name = source, source.name
    counts = DEFAULT_COUNTS.get(name, (None, None))
    n_meshes = counts[0] if n_meshes is None else n_meshes
    n_pairs = counts[1] if n_pairs is None else n_pairs
    if attributes is None:
        attributes = DEFAULT_ATTRIBUTES.get(
            name, src.attribute_names[:1] if name in DEFAULT_COUNTS else ()
        )
    attributes = tuple(attributes)
    if n_meshes is not None and n_meshes < 2:
        raise SourceError(f"need at least 2 meshes, got {n_meshes}")
    if n_pairs is not None and n_pairs < 0:
        raise SourceError(f"number of pairs must be >= 0, got {n_pairs}")
    if pair_gap is not None and not 0.0 < pair_gap <= 0.5:
        raise SourceError(f"the pairs' minimum quantile gap must be in (0, 0.5], got {pair_gap}")
    return src, name, n_meshes, n_pairs, attributes


def _write_meshes(
    writer: DatasetWriter,
    src: MeshSource,
    name: str,
    samples: Samples,
    attr: np.ndarray,
    n_verts: int,
    batch: int,
    progress: Callable[[int, int], None] | None,
) -> None:
    """Generate the meshes batch by batch into the writer's (N, V, 3) array.

    Where the source can measure its meshes, the NaN entries of the (N, A) ``attr`` are filled
    in place with the measured values.

    Raises:
        DatasetError: a batch of the wrong shape or with non-finite coordinates.
    """
    attributes = samples.attribute_names
    n = len(samples.params)
    measure = getattr(src, "measure", None)
    verts = writer.open_verts(n, n_verts)
    for s in range(0, n, batch):
        chunk = src.vertices(samples.params[s : s + batch])
        if chunk.shape != (len(chunk), n_verts, 3) or not np.isfinite(chunk).all():
            raise DatasetError(f"source {name} gave bad meshes {chunk.shape} at index {s}")
        verts[s : s + len(chunk)] = chunk
        if measure is not None:
            measured = measure(chunk, attributes)
            fill = np.isnan(attr[s : s + len(chunk)])
            attr[s : s + len(chunk)][fill] = measured[fill]
        if progress is not None:
            progress(min(s + batch, n), n)


def _metadata(
    name: str,
    source_options: dict[str, Any] | None,
    samples: Samples,
    template: Template,
    pairs: Pairs,
    mesh_split: np.ndarray,
    dropped: int,
    *,
    seed: int,
    holdout: float,
    label_noise: float,
    pair_gap: float | None,
    chart_size: int | None,
) -> dict[str, Any]:
    """The dataset's meta.json record: what was built, from what, with which settings.

    Args:
        mesh_split: (N,) split of each mesh; ``dropped``: pairs dropped across the split.
    """
    n_train = int((pairs.split == TRAIN).sum())
    return {
        "format": FORMAT,
        "version": VERSION,
        "source": name,
        "source_options": {k: str(v) for k, v in (source_options or {}).items()},
        "attribute_names": list(samples.attribute_names),
        "attribute_units": list(samples.attribute_units),
        "param_names": list(samples.param_names),
        "part_names": list(template.part_names),
        "counts": {
            "meshes": len(samples.params),
            "vertices": len(template.verts),
            "faces": len(template.faces),
            "pairs": len(pairs),
            "pairs_train": n_train,
            "pairs_holdout": len(pairs) - n_train,
            "pairs_dropped_across_split": dropped,
            "meshes_train": int((mesh_split == TRAIN).sum()),
            "meshes_holdout": int((mesh_split != TRAIN).sum()),
            "labels_flipped": int(pairs.flipped.sum()),
        },
        "seed": seed,
        "holdout": holdout,
        "label_noise": label_noise,
        "pairs_from": "ends" if pair_gap is None else f"range, quantile gap >= {pair_gap}",
        "chart_size": int(chart_size or template.chart_size),
        "structure": template.structure.to_json(),
        "sampling": samples.info,
        "provenance": _provenance(name),
    }


def _split_own_pairs(
    samples: Samples,
    n: int,
    n_pairs: int | None,
    holdout: float,
    label_noise: float,
    rng_split: np.random.Generator,
    rng_pairs: np.random.Generator,
) -> tuple[np.ndarray, Pairs, int]:
    """Split a source's own comparisons, holding out meshes that cut few answers.

    Every answer dropped for crossing the split is named in one `DatasetWarning`.

    Returns:
        The (N,) mesh split, the kept pairs and the number of pairs dropped.
    """
    i, j, labels = samples.pairs
    rows = samples.pair_rows
    if rows is None:  # a source without a file: number the pairs instead
        rows = np.where(labels >= 0, np.arange(len(i))[:, None] + 1, -1)
    if n_pairs is not None and n_pairs < len(i):
        keep = np.sort(rng_pairs.choice(len(i), n_pairs, replace=False))
        i, j, labels, rows = i[keep], j[keep], labels[keep], rows[keep]
    answers = (labels >= 0).sum(axis=1)
    mesh_split = split_meshes_for_pairs(n, holdout, i, j, answers, rng_split)
    pairs, dropped = split_given_pairs(i, j, labels, mesh_split, label_noise, rng_pairs)
    if dropped:
        names = samples.info.get("files") or [f"mesh {k}" for k in range(n)]
        message = dropped_answers_message(
            i, j, labels, rows, crossing(i, j, mesh_split), names, samples.attribute_names,
            samples.info.get("pairs_file", "the pairs"),
        )  # fmt: skip
        warnings.warn(message, DatasetWarning, stacklevel=3)
    return mesh_split, pairs, dropped


def _provenance(name: str) -> dict[str, Any]:
    out = {
        "rank3dgan": rank3dgan.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    if name.startswith("anny"):
        from rank3dgan.data.anny_model import anny_version

        out["anny"] = anny_version()
        out["anny_license"] = "Apache-2.0 code, CC0 MakeHuman assets"
    return out


def summary(ds: Dataset) -> str:
    """A few lines describing a dataset (for the CLI)."""
    c = ds.meta["counts"]
    lines = [
        f"{ds.path}: {ds.meta['source']}, {c['meshes']} meshes x {c['vertices']} vertices "
        f"({c['meshes_holdout']} held out)",
        f"attributes: {', '.join(ds.attribute_names)}; pairs {c['pairs']} "
        f"({c['pairs_train']} train, {c['pairs_holdout']} holdout, {c['labels_flipped']} "
        "labels flipped)",
        f"structure: {len(ds.structure.landmarks)} landmarks, {len(ds.structure.groups)} "
        f"{ds.structure.kind} charts at {ds.chart_size}^2; content hash "
        f"{ds.meta['content_hash'][:12]}",
    ]
    return "\n".join(lines)


def dataset_size_bytes(path: str | os.PathLike) -> int:
    """Total bytes of a dataset directory."""
    return sum(p.stat().st_size for p in Path(path).iterdir())
