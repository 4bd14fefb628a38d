"""docs/own-data.md, command by command, on a small generated folder of OBJ files: prepare
(the built-in structure, no pairs yet), label (simulated), pairs add, train, generate, view."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import tinymodels


def run_cli(*args):
    proc = subprocess.run(
        [sys.executable, "-m", "rank3dgan", *map(str, args)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="module")
def folder(build_once):
    """40 anny-body-lite bodies as OBJ files, and their hidden muscle values."""
    import trimesh

    from rank3dgan.data import prepare_dataset

    def make(out):
        ds = prepare_dataset("anny-body-lite", out / "source", n_meshes=40, n_pairs=10, seed=3)
        (out / "bodies").mkdir()
        for k in range(len(ds)):
            mesh = trimesh.Trimesh(np.asarray(ds.verts[k]), ds.faces, process=False)
            mesh.export(out / "bodies" / f"body{k:03d}.obj")
        muscle = ds.params[:, list(ds.meta["param_names"]).index("muscle")]
        np.save(out / "muscle.npy", muscle.astype(np.float64))

    return build_once("own-data-folder", make)


def test_the_walkthrough_runs_from_obj_files_to_a_slider(folder, tmp_path):
    from rank3dgan.data import load_dataset

    data, answers, run = tmp_path / "mine", tmp_path / "athletic.csv", tmp_path / "run"
    prep = run_cli("prepare", "--source", "folder", "--path", folder / "bodies", "--out", data)
    assert "using the anny-body-lite structure" in prep.stderr
    assert load_dataset(data).attribute_names == ()
    run_cli("label", "--data", data, "--attribute", "athletic", "--out", answers,
            "--simulate", folder / "muscle.npy", "--answers", 40)  # fmt: skip
    added = run_cli("pairs", "add", data, "--answers", answers, "--attribute", "athletic")
    assert "training pairs" in added.stdout
    ds = load_dataset(data)
    assert ds.attribute_names == ("athletic",)
    tiny = [f"--set={k}={v}" for k, v in tinymodels.TINY.items() if k != "attributes"]
    run_cli("train", "--preset", "cpu-body", "--data", data, "--out", run, "--steps", 3, *tiny)
    out = tmp_path / "sweep"
    run_cli("generate", "--checkpoint", run / "checkpoint-last.pt", "--attribute", "athletic",
            "--out", out)  # fmt: skip
    assert (out / "grid.png").exists() and len(list(out.glob("*.obj"))) >= 2

    from rank3dgan.viewer import start_viewer

    app = start_viewer(run / "checkpoint-last.pt", port=0)
    try:
        assert [k for k in app.controls if k.startswith("r:")] == ["r:athletic"]
    finally:
        app.stop()
