"""The `rank3dgan charts` contract, run as a real process: outputs, JSON, clear errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from PIL import Image

from testmeshes import OCTA_TRIPLETS, bumpy_sphere, disk_patch, extreme_landmarks

TRIPLETS = [",".join(map(str, t)) for t in OCTA_TRIPLETS]


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "rank3dgan", *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory):
    v, f = bumpy_sphere(3)
    path = tmp_path_factory.mktemp("mesh") / "sphere.obj"
    trimesh.Trimesh(v, f, process=False).export(path)
    return path, extreme_landmarks(v)


def test_charts_writes_npz_and_png(sphere_file, tmp_path):
    path, landmarks = sphere_file
    out, png = tmp_path / "charts.npz", tmp_path / "charts.png"
    result = run(
        "charts", path, "--landmarks", *landmarks, "--triplets", *TRIPLETS,
        "--size", 16, "--out", out, "--png", png,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = np.load(out)
    assert data["charts"].shape == (6, 3, 16, 16) and data["charts"].dtype == np.float32
    assert data["landmarks"].tolist() == landmarks
    assert str(data["kind"]) == "sphere"
    assert Image.open(png).size[0] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["charts.npz", "charts.png"]


def test_roundtrip_json(sphere_file):
    path, landmarks = sphere_file
    result = run(
        "charts", "roundtrip", path, "--landmarks", *landmarks, "--triplets", *TRIPLETS,
        "--size", 32, "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for key in ("mean_mm", "median_mm", "p99_mm", "max_mm", "flipped_triangles", "coverage_ok"):
        assert key in report
    assert report["flipped_triangles"] == 0 and report["coverage_ok"] and report["rigid"]
    assert 0 < report["median_mm"] <= report["p99_mm"] <= report["max_mm"]
    in_cm = json.loads(
        run(
            "charts", "roundtrip", path, "--landmarks", *landmarks, "--triplets", *TRIPLETS,
            "--size", 32, "--json", "--units", "cm",
        ).stdout
    )  # fmt: skip
    assert in_cm["mean_mm"] == pytest.approx(report["mean_mm"] / 100)


def test_disk_quadruplet(tmp_path):
    v, f, cones = disk_patch(3)
    path = tmp_path / "disk.ply"
    trimesh.Trimesh(v, f, process=False).export(path)
    result = run(
        "charts", "roundtrip", path, "--landmarks", *cones, "--triplets", "0,1,2,3",
        "--size", 32, "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["kind"] == "disk"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--landmarks", 0, 1, 99999, "--triplets", "0,1,2"], "out of range"),
        (["--landmarks", 0, 1, 1, "--triplets", "0,1,2"], "repeated"),
        (["--landmarks", 0, 1, 2, "--triplets", "0,1,7"], "landmark index 7"),
        (["--landmarks", 0, 1, 2], "give the chart structure"),
        (["--landmarks", 0, 1, 2, "--triplets", "0,1,2", "--size", 15], "even"),
    ],
)
def test_bad_arguments_exit_cleanly(sphere_file, tmp_path, args, message):
    path, _ = sphere_file
    out = tmp_path / "c.npz"
    result = run("charts", path, *args, "--out", out)
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_bad_meshes_exit_cleanly(tmp_path):
    torus = tmp_path / "torus.obj"
    trimesh.creation.torus(1.0, 0.3).export(torus)
    result = run("charts", "roundtrip", torus, "--landmarks", 0, 5, 9, "--triplets", "0,1,2")
    assert result.returncode == 2 and "genus 1" in result.stderr
    assert "Traceback" not in result.stderr
    result = run("charts", "roundtrip", tmp_path / "none.obj", "--landmarks", 0, 1, 2,
                 "--triplets", "0,1,2")  # fmt: skip
    assert result.returncode == 2 and "no such file" in result.stderr


def test_unwritable_output_folder(sphere_file, tmp_path):
    path, landmarks = sphere_file
    out = tmp_path / "missing" / "c.npz"
    result = run("charts", path, "--landmarks", *landmarks, "--triplets", *TRIPLETS,
                 "--size", 8, "--out", out)  # fmt: skip
    assert result.returncode == 2 and "does not exist" in result.stderr


def test_help_lists_no_hidden_alias():
    from rank3dgan.cli import build_parser

    text = build_parser().format_help()
    assert "SUPPRESS" not in text
    assert "charts-roundtrip" not in text
    assert "charts" in text
