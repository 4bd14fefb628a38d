"""Planted sliders through the real ``evaluate`` path (control issue): a slider that only
scales the body must fail the leakage target, one that moves along a known weight direction
must pass it with leakage near 0; and the effect / leakage arithmetic on known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.evaluation import EvalConfig, evaluate
from rank3dgan.evaluation.measures import mesh_measures, slider_effect

from planted import planted_model

CFG = EvalConfig(n_samples=16, sweep_latents=8, sweep_steps=3, kid_subsets=2,
                 max_train_reference=200, fcn_steps=1, editing_meshes=0)  # fmt: skip


@pytest.fixture(scope="module")
def planted_data(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("planted") / "lite"
    prepare_dataset("anny-body-lite", out, n_meshes=300, n_pairs=100, holdout=0.2, seed=5)
    return out


@pytest.fixture(scope="module")
def host_model(planted_data, tmp_path_factory):
    """A real TrainedModel (2 training steps) whose generator the tests replace."""
    from rank3dgan.training import load_checkpoint, train

    overrides = dict(generator_output="basis:8", mlp_widths=(8,), latent_dim=8,
                     generator_widths=(8, 8, 8, 8), batch_size=4, pair_batch_size=2,
                     encoder_steps=0, eval_every=1000, sample_every=0,
                     calibration_codes=8)  # fmt: skip
    run = tmp_path_factory.mktemp("planted") / "run"
    return load_checkpoint(train("cpu-body", planted_data, run, 2, overrides=overrides))


@pytest.fixture(scope="module")
def quick_fcn(planted_data):
    """One 1-step chart FCN for both evaluations (the mean-FID is not what they test)."""
    from rank3dgan.evaluation.fcn import train_fcn

    return train_fcn(planted_data, None, steps=CFG.fcn_steps)[0]


def _train_verts(data):
    from rank3dgan.data import load_dataset

    ds = load_dataset(data)
    train = ds.mesh_split == 0
    return ds, torch.from_numpy(np.asarray(ds.verts[train], np.float32)), ds.params[train]


def _base(z, verts):
    """A real training mesh per latent, picked from z deterministically: (B, V, 3)."""
    idx = (z[:, 0].abs() * 1e4).long() % len(verts)
    return verts[idx]


def test_a_size_only_slider_fails_the_leakage_target(host_model, planted_data, quick_fcn):
    _, verts, _ = _train_verts(planted_data)

    def scaled(z, r):
        base = _base(z, verts)
        centre = base.mean(1, keepdim=True)
        return centre + (base - centre) * (1 + 0.1 * r[:, :1, None])

    report = evaluate(planted_model(host_model, scaled), planted_data, quick_fcn, config=CFG)
    control = report["control"]["weight"]
    assert control["effect_measure"] == "volume" and control["effect_sd"] > 0.5
    # Height moves as much as volume does, in real SDs: leakage far above 0.1.
    assert control["leakage"]["height"]["leakage"] > 0.5
    assert control["leakage"]["size"]["leakage"] > 0.5
    assert report["targets"]["leakage[weight -> height]"]["met"] is False


def test_a_slider_along_the_weight_direction_passes_with_no_leakage(
    host_model, planted_data, quick_fcn
):
    ds, verts, params = _train_verts(planted_data)
    names = list(ds.meta["param_names"])
    x = np.c_[np.ones(len(params)), params]  # (N, 1 + Q)
    coef, *_ = np.linalg.lstsq(x, verts.reshape(len(verts), -1).numpy(), rcond=None)
    weight_dir = torch.from_numpy(coef[1 + names.index("weight")].astype(np.float32))

    def heavier(z, r):
        return _base(z, verts) + 0.4 * r[:, :1, None] * weight_dir.reshape(1, -1, 3)

    report = evaluate(planted_model(host_model, heavier), planted_data, quick_fcn, config=CFG)
    control = report["control"]["weight"]
    assert control["effect_sd"] > 1.0
    assert control["leakage"]["height"]["leakage"] < 0.05
    assert report["targets"]["leakage[weight -> height]"]["met"] is True
    assert report["targets"]["effect_sd[weight: volume]"]["met"] is True


def test_slider_effect_on_known_numbers():
    rng = np.random.default_rng(0)
    real_t = rng.normal(0, 2.0, 20000)
    real_o = 0.5 * real_t / 2.0 * 3.0 + rng.normal(0, 3.0 * np.sqrt(0.75), 20000)  # slope 0.5
    target = np.stack([np.full(10, -2.0), np.full(10, 2.0)], axis=1)  # Delta = 4 = 2 SD
    other = np.stack([np.zeros(10), np.full(10, 3.0)], axis=1)  # Delta = 3 = 1 SD
    out = slider_effect(target, {"o": other}, real_t, {"o": real_o})
    assert out["effect_sd"] == pytest.approx(2.0, rel=0.02)
    leak = out["leakage"]["o"]
    assert leak["leakage"] == pytest.approx(0.5, rel=0.03)
    assert leak["real_slope"] == pytest.approx(0.5, abs=0.02)
    assert leak["leakage_excess"] == pytest.approx(0.0, abs=0.03)  # it moves as real data do
    assert out["ends"]["inside"]  # -2 and 2 SD... of sigma 2: -2, 2 are within p2..p98
    wide = slider_effect(target * 3, {}, real_t, {})
    assert not wide["ends"]["inside"] and wide["ends"]["high_end_above_p98"] == 1.0


def test_mesh_measures_of_a_box():
    import trimesh

    box = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    verts, faces = np.asarray(box.vertices), np.asarray(box.faces)
    m = mesh_measures(verts[None], faces, closed=True, up_axis=2)
    assert m["height"][0] == pytest.approx(0.5) and m["width"][0] == pytest.approx(2.0)
    assert m["depth"][0] == pytest.approx(1.0)
    assert m["volume"][0] == pytest.approx(1000.0)  # 1 m^3 in litres


def test_real_slope_is_taken_along_the_attribute_when_it_is_known():
    """Volume grows with weight and with height; weight does not change height. A slider that
    moves volume and not height has no excess leakage along the attribute, though height and
    volume are correlated in the data."""
    rng = np.random.default_rng(1)
    weight, height = rng.normal(size=(2, 20000))
    volume = weight + height  # (N,)
    target = np.stack([np.full(8, -1.0), np.full(8, 1.0)], axis=1)  # volume moves
    flat = np.zeros((8, 2))  # height does not
    by_measure = slider_effect(target, {"height": flat}, volume, {"height": height})
    assert by_measure["leakage"]["height"]["real_slope"] == pytest.approx(0.707, abs=0.02)
    along = slider_effect(target, {"height": flat}, volume, {"height": height}, weight)
    assert along["leakage"]["height"]["real_slope"] == pytest.approx(0.0, abs=0.03)
    assert along["leakage"]["height"]["leakage_excess"] == pytest.approx(0.0, abs=0.03)
