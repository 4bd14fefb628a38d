"""Every baseline kind through the command line on a tiny dataset: train, save, load,
generate, evaluate; and the errors a user meets."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from rank3dgan.cli import main

TINY = {
    "linear": [],
    "voxel": ["--set", "resolution=8", "--set", "widths=[8]", "--set", "batch_size=4"],
    "atlasnet": [
        "--set", "points=256", "--set", "train_points=64", "--set", "patches=2",
        "--set", "encoder_widths=[8, 16]", "--set", "bottleneck=8",
        "--set", "decoder_widths=[16]", "--set", "ranker_widths=[8, 16]",
        "--set", "ranker_head=[8]", "--set", "batch_size=4", "--set", "ranker_steps=2",
        "--set", "grid=4",
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def lite_data(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("baseline-data") / "lite"
    prepare_dataset("anny-body-lite", out, n_meshes=40, n_pairs=60, holdout=0.25, seed=1)
    return out


@pytest.fixture(scope="module", params=sorted(TINY))
def trained(request, lite_data, tmp_path_factory):
    kind = request.param
    run = tmp_path_factory.mktemp(f"baseline-{kind}") / "run"
    argv = ["baseline", "train", "--kind", kind, "--data", str(lite_data), "--out", str(run)]
    steps = [] if kind == "linear" else ["--steps", "2"]  # linear is fitted in closed form
    assert main([*argv, *steps, "--quiet", *TINY[kind]]) == 0
    return kind, run


def test_train_writes_a_checkpoint_that_loads_and_generates(trained, tmp_path):
    from rank3dgan.baselines import load_baseline

    kind, run = trained
    record = json.loads((run / "record.json").read_text())
    assert record["kind"] == kind and record["record"]["kind"] == kind
    model = load_baseline(run / "checkpoint-last.pt")
    assert model.kind == kind and model.attribute_names == ("weight",)
    z = model.sample_latents(2, seed=0)
    first, again = model.mesh_list(z, 0.5), model.mesh_list(z, 0.5)
    for (v, f), (v2, f2) in zip(first, again):
        assert np.array_equal(v, v2) and np.array_equal(f, f2)
        assert np.isfinite(v).all() and (len(f) == 0 or f.max() < len(v))
    out = tmp_path / "gen"
    argv = ["generate", "--checkpoint", str(run / "checkpoint-last.pt"), "--steps", "3"]
    assert main([*argv, "--out", str(out), "--size", "48"]) == 0
    files = sorted(out.glob("*.obj"))
    assert len(files) == 3 and (out / "latents.json").is_file()
    mesh = trimesh.load(files[0], process=False)
    assert mesh.vertices.shape == first[0][0].shape or kind != "linear"
    # The run directory itself stands for its checkpoint-last.pt, as a GAN run's does.
    from_dir = load_baseline(run).mesh_list(z, 0.5)
    assert all(np.array_equal(v, v2) for (v, _), (v2, _) in zip(first, from_dir))
    out_dir = tmp_path / "gen-dir"
    argv[2] = str(run)
    assert main([*argv, "--out", str(out_dir), "--size", "48"]) == 0
    assert len(sorted(out_dir.glob("*.obj"))) == 3


def test_evaluate_reports_control_and_nearest_real(trained, lite_data, capsys):
    from rank3dgan.evaluation.systems import SystemEvalConfig, evaluate_baseline

    kind, run = trained
    small = SystemEvalConfig(sweeps=2, steps=3, samples=2, points=500, reference=8, holdout=2)
    report = evaluate_baseline(run / "checkpoint-last.pt", lite_data, config=small)
    assert report["system"] == kind
    weight = report["control"]["weight"]
    assert weight["effect_measure"] == "volume"
    assert set(report["nearest_real"]) >= {"generated_mm", "holdout_mm", "ratio"}
    if kind == "linear":  # a real slider from the first fit, and the CLI's own path
        # (30 training meshes: the real SDs are rough; lite3000 gives height leakage 0.04)
        assert weight["effect_sd"] > 1.0 and weight["leakage"]["height"]["leakage"] < 0.5
        argv = ["evaluate", "--checkpoint", str(run / "checkpoint-last.pt")]
        assert main([*argv, "--data", str(lite_data), "--samples", "2", "--json"]) == 0
        cli = json.loads(capsys.readouterr().out)
        assert cli["control"]["weight"]["effect_sd"] > 1.0
        assert cli["nearest_real"]["ratio"] < 1.5


def test_linear_checkpoint_edits_and_others_say_they_cannot(trained, lite_data, tmp_path, capsys):
    from rank3dgan.data import load_dataset

    kind, run = trained
    ds = load_dataset(lite_data)
    body = tmp_path / "body.obj"
    trimesh.Trimesh(ds.verts[0], ds.faces, process=False).export(body)
    argv = ["edit", "--checkpoint", str(run / "checkpoint-last.pt"), "--mesh", str(body)]
    code = main([*argv, "--to", "0.5", "--out", str(tmp_path / "edited.obj")])
    err = capsys.readouterr().err
    if kind == "linear":
        assert code == 0 and (tmp_path / "edited.obj").is_file()
    else:
        assert code == 2 and "own topology" in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "edited.obj").exists()


def test_unknown_kind_is_one_line(lite_data, tmp_path, capsys):
    argv = ["baseline", "train", "--kind", "nerf", "--data", str(lite_data)]
    assert main([*argv, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown baseline kind 'nerf'" in err[0] and "linear" in err[0]
    assert not (tmp_path / "r").exists()


def test_dataset_without_pairs_is_one_line(lite_data, tmp_path, capsys):
    from rank3dgan.data import prepare_dataset

    empty = tmp_path / "nopairs"
    prepare_dataset("anny-body-lite", empty, n_meshes=12, n_pairs=0, holdout=0.25, seed=2)
    argv = ["baseline", "train", "--kind", "linear", "--data", str(empty)]
    assert main([*argv, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no training pairs" in err[0] and "--pairs" in err[0]
    assert not (tmp_path / "r").exists()


def test_unknown_setting_and_preset(lite_data, tmp_path, capsys):
    base = ["baseline", "train", "--data", str(lite_data), "--out", str(tmp_path / "r")]
    assert main([*base, "--kind", "voxel", "--set", "widht=3"]) == 2
    assert "unknown voxel setting(s) widht" in capsys.readouterr().err
    assert main([*base, "--kind", "atlasnet", "--preset", "huge"]) == 2
    assert "unknown atlasnet preset 'huge'" in capsys.readouterr().err
