"""``rank3dgan inspect DIR``: what a dataset holds, with pictures of meshes and charts."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rank3dgan.data.dataset import load_dataset
from rank3dgan.data.prepare import summary


def attribute_table(attributes: np.ndarray, names: tuple[str, ...]) -> list[dict]:
    """Per-attribute min / mean / max of the ground truth.

    Args:
        attributes: (N, A) values.
        names: the A attribute names.
    """
    return [
        {
            "attribute": name,
            "min": float(attributes[:, a].min()),
            "mean": float(attributes[:, a].mean()),
            "max": float(attributes[:, a].max()),
        }
        for a, name in enumerate(names)
    ]


def quantile_meshes(attributes: np.ndarray, count: int) -> np.ndarray:
    """Mesh ids spread evenly over the first attribute's range (low to high), shape (count,)."""
    order = np.argsort(attributes[:, 0], kind="stable")
    picks = np.linspace(0, len(order) - 1, min(count, len(order))).round().astype(np.int64)
    return order[picks]


def inspect_dataset(
    path: str | os.PathLike, out_dir: str | os.PathLike | None = None, count: int = 6
) -> dict:
    """Describe a dataset and render its meshes and charts.

    Writes ``meshes.png`` (``count`` meshes spread over the first attribute, front and side,
    one camera) and ``charts.png`` (the charts of the first of them) to ``out_dir``.

    Args:
        path: a dataset directory.
        out_dir: where to write the pictures (default ``out/inspect/<dataset name>``).
        count: meshes in the picture.

    Returns:
        A JSON-friendly dict: the summary text, counts, attribute ranges, pair label counts
        and the picture paths.
    """
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.charts.picture import save_chart_png
    from rank3dgan.render import render_grid, save_png

    ds = load_dataset(path)
    out = Path(out_dir) if out_dir is not None else Path("out/inspect") / Path(path).name
    out.mkdir(parents=True, exist_ok=True)
    names = ds.attribute_names
    ids = quantile_meshes(ds.attributes, count)
    verts = np.asarray(ds.verts[ids], dtype=np.float64)
    labels = [
        f"#{i} " + " ".join(f"{n}={ds.attributes[i, a]:.2f}" for a, n in enumerate(names[:2]))
        for i in ids
    ]
    grid = render_grid(verts, ds.faces, cols=min(3, len(ids)), labels=labels)
    meshes_png = save_png(grid, out / "meshes.png")
    ops = build_chart_operators(ds.template_verts, ds.faces, ds.structure, ds.chart_size)
    charts_png = save_chart_png(ops.sample(verts[0]), out / "charts.png", per_chart=True)
    labels_per_attribute = {
        name: {
            "more": int((ds.pairs.labels[:, a] == 1).sum()),
            "less": int((ds.pairs.labels[:, a] == 0).sum()),
            "not_compared": int((ds.pairs.labels[:, a] == -1).sum()),
        }
        for a, name in enumerate(names)
    }
    return {
        "summary": summary(ds),
        "meshes": len(ds),
        "vertices": int(ds.template_verts.shape[0]),
        "charts": ds.structure.n_charts,
        "chart_size": ds.chart_size,
        "attributes": attribute_table(np.asarray(ds.attributes), names),
        "pair_labels": labels_per_attribute,
        "pictures": {"meshes": str(meshes_png), "charts": str(charts_png)},
    }
