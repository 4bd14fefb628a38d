"""`rank3dgan prepare`, `inspect` and `charts roundtrip --data` as real processes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "rank3dgan", *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "lite"
    result = run(
        "prepare", "--source", "anny-body-lite", "--attributes", "weight", "--meshes", 60,
        "--pairs", 20, "--seed", 0, "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "60 meshes" in result.stdout and "prepare: 60/60" in result.stderr
    return out


def test_roundtrip_over_a_dataset(dataset):
    result = run("charts", "roundtrip", "--data", dataset, "--count", 3, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["meshes"] == 3 and report["flatten"] == "template"
    assert report["flipped_triangles"] == 0 and report["coverage_ok"]
    assert 0 < report["mean_mm"] < 10  # template W on meshes of one topology (lite: ~5 mm)
    own = json.loads(
        run("charts", "roundtrip", "--data", dataset, "--count", 2, "--flatten", "per-mesh",
            "--json").stdout
    )  # fmt: skip
    assert own["flatten"] == "per-mesh" and own["mean_mm"] > 0


def test_inspect_prints_and_renders(dataset, tmp_path):
    result = run("inspect", dataset, "--out", tmp_path, "--count", 4, "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["meshes"] == 60 and info["attributes"][0]["attribute"] == "weight"
    labels = info["pair_labels"]["weight"]
    assert labels["more"] + labels["less"] + labels["not_compared"] == 20
    for png in info["pictures"].values():
        assert Image.open(png).size[0] > 100


def test_a_small_dataset_prepares_with_one_warning(tmp_path, capsys):
    """20 meshes keep 2 for holdout; with seed 2 both are light, so no held-out pair exists."""
    from rank3dgan.cli import main

    def prepare(out, meshes, pairs, *more):
        return main(["prepare", "--source", "anny-body-lite", "--attributes", "weight",
                     "--meshes", str(meshes), "--pairs", str(pairs), "--quiet",
                     "--out", str(tmp_path / out), *more])  # fmt: skip

    assert prepare("small", 20, 10, "--seed", "2") == 0
    out, err = capsys.readouterr()
    assert err.count("warning") == 1 and "rank3dgan: warning: the held-out meshes (2)" in err
    assert "allow 0 of the 1 held-out pairs" in err and "--meshes" in err
    assert "pairs 9 (9 train, 0 holdout" in out
    # one training mesh cannot give a pair: a one-line error naming the flag
    assert prepare("two", 2, 2, "--holdout", "0.4") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "use more meshes (--meshes)" in err
    # pairs over the whole range: recorded, and a gap no mesh can keep is refused up front
    assert prepare("range", 40, 20, "--pair-gap", "0.3") == 0
    meta = json.loads((tmp_path / "range" / "dataset.json").read_text())
    assert meta["pairs_from"] == "range, quantile gap >= 0.3"
    # meshes over the whole range: the middle the paper's ends leave empty is filled
    assert prepare("spread", 40, 20, "--spread", "range", "--pair-gap", "0.3") == 0
    meta = json.loads((tmp_path / "spread" / "dataset.json").read_text())
    assert meta["source_options"] == {"spread": "range"}
    weight = np.load(tmp_path / "spread" / "attributes.npy")[:, 0]
    assert ((weight > 0.3) & (weight < 0.7)).sum() >= 8  # 40% of 40 expected
    capsys.readouterr()
    assert prepare("wide", 40, 20, "--pair-gap", "0.8") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gap must be in (0, 0.5]" in err
    assert not (tmp_path / "wide").exists()


def test_dataset_errors_are_one_line(tmp_path):
    for args in (
        ("inspect", tmp_path / "missing"),
        ("charts", "roundtrip", "--data", tmp_path / "missing"),
        ("prepare", "--source", "nope", "--out", tmp_path / "x"),
    ):
        result = run(*args)
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert result.stderr.startswith("rank3dgan: error:")
    assert not (tmp_path / "x").exists()


def test_roundtrip_of_a_builtin_template_needs_no_structure(dataset, tmp_path):
    import trimesh

    from rank3dgan.data import load_dataset

    ds = load_dataset(dataset)
    path = tmp_path / "lite.obj"
    trimesh.Trimesh(ds.verts[0], ds.faces, process=False).export(path)
    result = run("charts", "roundtrip", path, "--size", 32, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["n_charts"] == ds.structure.n_charts and report["flipped_triangles"] == 0
    other = tmp_path / "ico.obj"
    trimesh.creation.icosphere(2).export(other)
    result = run("charts", "roundtrip", other)
    assert result.returncode == 2 and "give the chart structure" in result.stderr
