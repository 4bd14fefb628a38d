"""The lift for generated charts (cone smoothing, DESIGN.md §2) has an accuracy bound on real
anny-body-lite meshes at the CPU presets' 32^2 charts (measured on 50 meshes: mean 5.3 mm,
p99 22 mm; without cone smoothing 4.8 / 19)."""

from __future__ import annotations

import numpy as np


def test_lift_generated_reconstructs_real_lite_bodies(tmp_path):
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.data import prepare_dataset

    ds = prepare_dataset("anny-body-lite", tmp_path / "lite", n_meshes=12, n_pairs=4, seed=2)
    ops = build_chart_operators(ds.template_verts, ds.faces, ds.structure, 32)
    verts = np.asarray(ds.verts, np.float64)  # (N, V, 3)
    err = {}
    for name in ("lift", "lift_generated"):
        lift = getattr(ops, name)
        back = np.stack([lift @ (ops.sampling @ v) for v in verts])
        err[name] = np.linalg.norm(back - verts, axis=-1) * 1000  # (N, V) mm
    assert err["lift_generated"].mean() < 6.5
    assert np.percentile(err["lift_generated"], 99) < 30.0
    # Cone smoothing only moves the cone vertices' 1-rings: it costs under 1 mm on average.
    assert err["lift"].mean() <= err["lift_generated"].mean() < err["lift"].mean() + 1.0
