"""Chart FCN, `evaluate` and the two CLI subcommands on tiny anny data and a 2-step model."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rank3dgan.cli import main as cli_main
from rank3dgan.evaluation import (
    ChartFCN,
    EvalConfig,
    EvaluationError,
    chart_pixel_labels,
    evaluate,
    load_fcn,
    train_fcn,
)

TINY = EvalConfig(
    n_samples=8,
    sweep_latents=2,
    sweep_steps=3,
    kid_subsets=3,
    max_train_reference=20,
    fcn_steps=2,
    editing_meshes=6,
    editing_pairs=2,
    editing_edits=2,
)


@pytest.fixture(scope="module")
def lite_data(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("eval") / "lite"
    prepare_dataset("anny-body-lite", out, n_meshes=40, n_pairs=60, holdout=0.25, seed=1)
    return out


@pytest.fixture(scope="module")
def checkpoint(lite_data, tmp_path_factory):
    from rank3dgan.training import train

    widths = (8, 8, 8, 8)
    overrides = dict(
        latent_dim=8, batch_size=4, pair_batch_size=2, encoder_steps=1, log_every=1,
        eval_every=2, sample_every=0, checkpoint_every=2, sample_count=1, sweep_points=2,
        generator_widths=widths, calibration_codes=8,
    )  # fmt: skip
    run = tmp_path_factory.mktemp("eval") / "run"
    return train("cpu-body", lite_data, run, steps=2, overrides=overrides, progress=False)


@pytest.fixture(scope="module")
def fcn_path(lite_data, tmp_path_factory):
    path = tmp_path_factory.mktemp("eval") / "fcn.pt"
    _, summary = train_fcn(lite_data, path, steps=3)
    assert 0.0 <= summary["pixel_accuracy"] <= 1.0 and summary["out"] == str(path)
    return path


def test_pixel_labels_take_the_heaviest_vertex():
    import scipy.sparse as sp

    # 2 charts of 2x2 pixels over 3 vertices.
    w = sp.csr_matrix(
        np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.2, 0.2, 0.6], [0.5, 0.4, 0.1]] * 2)
    )
    labels = chart_pixel_labels(w, np.array([3, 1, 2]), 2)
    assert labels.shape == (2, 2, 2)
    np.testing.assert_array_equal(labels[0], [[3, 1], [2, 3]])


def test_fcn_logits_are_exactly_invariant_under_the_chart_group():
    from rank3dgan.charts.symmetry import reflect_disk, rotate_sphere

    torch.manual_seed(0)
    x = torch.randn(2 * 3, 3, 8, 8)
    sphere = ChartFCN(5, 3, "sphere")
    out = sphere(x)
    assert out.shape == (6, 5, 8, 8)
    torch.testing.assert_close(rotate_sphere(out, 1), out)
    disk = ChartFCN(4, 1, "disk")
    out = disk(torch.randn(2, 3, 8, 8))
    torch.testing.assert_close(reflect_disk(out, True, False), out)
    assert sphere.penultimate(x).shape == (6, 32, 8, 8)  # feature_dim channels
    with pytest.raises(EvaluationError, match="square charts"):
        sphere(torch.randn(6, 3, 6, 6))


def test_fcn_checkpoint_round_trip(fcn_path, lite_data):
    from rank3dgan.data import load_dataset

    net = load_fcn(fcn_path)
    ds = load_dataset(lite_data)
    assert net.num_charts == ds.structure.n_charts
    assert net.info["num_vertices"] == len(ds.template_verts)
    state = torch.load(fcn_path, weights_only=True)
    assert state["format"] == "rank3dgan-fcn"
    assert float(net.feature_scale) > 0 and float(net.feature_scale) != 1.0
    charts = torch.randn(2, net.num_charts, 3, 32, 32) * 0.1
    assert net.features(charts).shape == (2, net.num_charts, 32)
    with pytest.raises(EvaluationError, match="no FCN checkpoint"):
        load_fcn(fcn_path.parent / "missing.pt")
    bad = fcn_path.parent / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(EvaluationError, match="unreadable"):
        load_fcn(bad)


def test_evaluate_reports_every_metric(checkpoint, lite_data, fcn_path, tmp_path):
    report = evaluate(checkpoint, lite_data, fcn=fcn_path, out_dir=tmp_path / "rep", config=TINY)
    json.dumps(report)  # JSON-able, no private arrays left
    keys = ("mean_fid", "mean_fid_real_floor", "mean_fid_matched_sd", "fid_draws", "kid",
            "ranking_accuracy", "control", "mmd_mm", "cov", "one_nna", "reconstruction_mm",
            "nearest_real", "targets")  # fmt: skip
    for key in keys:
        assert key in report, key
    assert report["mean_fid"] >= 0 and 0 <= report["cov"] <= 1 and 0 <= report["one_nna"] <= 1
    assert report["fid_draws"] == TINY.fid_draws and report["mean_fid_real_floor_sd"] > 0
    assert "draws) |" in (tmp_path / "rep" / "report.md").read_text()
    control = report["control"]["weight"]
    assert control["effect_measure"] == "volume"
    assert set(control["leakage"]) >= {"height", "width", "size", "ridge muscle", "ridge height"}
    assert any(k.startswith("part_size ") for k in control["leakage"])
    assert "mass" not in control["leakage"]  # a function of volume, not leakage
    assert "volume" in control["secondary"]["geometric"]
    assert {"effect_sd[weight: volume]", "leakage[weight -> height]", "cov", "one_nna",
            "nearest_real_ratio[random]", "nearest_real_ratio[sweep weight]"} <= set(
        report["targets"])  # fmt: skip
    assert 0 <= report["ranking_accuracy"]["weight"]["accuracy"] <= 1
    assert report["nearest_real"]["holdout_pipeline_mm"] > 0
    assert (tmp_path / "rep" / "report.md").exists()
    saved = json.loads((tmp_path / "rep" / "results.json").read_text())
    assert saved["mean_fid"] == report["mean_fid"]
    assert (tmp_path / "rep" / "sweep_weight.png").exists()
    # The editing section: r* against the true weight, transfer, edit --to, and its rows.
    editing = report["editing"]["weight"]
    assert -1 <= editing["spearman_r"] <= 1 and editing["roundtrip_mm"] > 0
    assert editing["transfer"]["pairs"] == 4 and len(editing["edit_to"]["landed"]) == 6
    assert {"editing_spearman[weight]", "transfer_mean[weight]", "edit_to_error[weight]",
            "editing_roundtrip_mm[weight]"} <= set(report["targets"])  # fmt: skip
    assert "## Editing and transfer" in (tmp_path / "rep" / "report.md").read_text()


def test_evaluate_without_fcn_trains_a_quick_one_and_says_so(checkpoint, lite_data):
    report = evaluate(checkpoint, lite_data, config=TINY)
    assert report["fcn"]["source"].startswith("trained now (2 steps")
    assert "report" not in report


def test_evaluate_refuses_another_template(lite_data):
    from types import SimpleNamespace

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.evaluate import _check_match

    ds = load_dataset(lite_data)
    other = SimpleNamespace(template_verts=ds.template_verts[:-1], faces=ds.faces)
    with pytest.raises(EvaluationError, match="template"):
        _check_match(other, ds)
    moved = SimpleNamespace(template_verts=ds.template_verts + 0.01, faces=ds.faces)
    with pytest.raises(EvaluationError, match="differ"):
        _check_match(moved, ds)


def test_cli_evaluate_and_train_fcn(checkpoint, lite_data, tmp_path, capsys):
    fcn = tmp_path / "f.pt"
    assert (
        cli_main(
            ["train-fcn", "--data", str(lite_data), "--out", str(fcn), "--steps", "2", "--json"]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 2 and fcn.exists()
    code = cli_main(["evaluate", "--checkpoint", str(checkpoint), "--data", str(lite_data),
                     "--fcn", str(fcn), "--samples", "8", "--json"])  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert "mean_fid" in report
    code = cli_main(
        ["evaluate", "--checkpoint", str(tmp_path / "none.pt"), "--data", str(lite_data)]
    )
    assert code == 2 and "error:" in capsys.readouterr().err
