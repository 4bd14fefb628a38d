"""Training learns (control issue): a small basis-head run through ``train()`` itself, with its
data pipeline, normaliser and pair batching, ranks held-out real pairs well above chance and
makes a slider whose independent measure (volume) rises; its encoder round trip and slider
calibration are checked on the same run."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.training import load_checkpoint, read_checkpoint, train
from rank3dgan.training.calibration import SliderCalibration, crossing

TINY_BASIS = dict(  # the cpu-body critic on 16^2 charts, small batches
    generator_output="basis:16",
    mlp_widths=(32,),
    latent_dim=8,
    batch_size=8,
    pair_batch_size=16,
    lr_generator=1e-3,
    lr_critic=4e-4,
    encoder_steps=150,
    encoder_lr=1e-3,
    log_every=50,
    eval_every=1000,
    sample_every=0,
    checkpoint_every=1000,
    sample_count=2,
    sweep_points=3,
    calibrate=True,
    calibration_codes=64,  # measured on 64 codes, as before the preset went to 1,024
    # The chart critic's rank head is what evaluate's ranking accuracy reads: train it every
    # step here (the cpu presets do every 4th, over 1,200 steps).
    chart_critic_every=1,
    # 16^2 charts instead of the preset's 32^2: the chart critic is most of a step's time, and
    # the fixture's run took 235 s of the suite's critical path at 32^2 (one core, the other
    # busy); at 16^2 every test below passes in a third of the time.
    chart_size=16,
    generator_widths=(128, 64, 32),
)
STEPS = 200
"""Measured with G at lr 4e-4: held-out rank accuracy 0.64 at step 100, 0.99 at step 150."""


@pytest.fixture(scope="module")
def learning_data(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("learn") / "lite"
    prepare_dataset("anny-body-lite", out, n_meshes=240, n_pairs=400, holdout=0.25, seed=3)
    return out


@pytest.fixture(scope="module")
def learned(learning_data, tmp_path_factory):
    run = tmp_path_factory.mktemp("learn") / "run"
    path = train("cpu-body", learning_data, run, steps=STEPS, overrides=TINY_BASIS, progress=False)
    return path


def test_training_learns_to_rank_and_to_move_volume(learned, learning_data):
    from rank3dgan.evaluation import EvalConfig, evaluate

    cfg = EvalConfig(n_samples=16, sweep_latents=8, sweep_steps=3, kid_subsets=2,
                     max_train_reference=120, fcn_steps=1, editing_meshes=0)  # fmt: skip
    report = evaluate(learned, learning_data, config=cfg, calibrated=False)
    assert report["ranking_accuracy"]["weight"]["accuracy"] > 0.8  # chance is 0.5
    control = report["control"]["weight"]
    assert control["effect_measure"] == "volume" and control["effect_trusted"]
    # Measured +0.75 SD of volume after 200 steps at 32^2 charts (0.99 held-out rank accuracy).
    assert control["effect_sd"] > 0.4, control["effect_sd"]
    # The basis head keeps meshes in the data's span: within a few times the held-out meshes'
    # distance (measured 1.76 here after 200 steps on 180 training meshes; the chart head of
    # round two was 8.6x after 2,000 steps on 2,700).
    assert report["nearest_real"]["ratio"] < 3.0


def test_training_learns_the_distribution_not_one_mode(learned, learning_data):
    """A collapsed generator stays in the data's span too, so the nearest-real ratio cannot
    see it; the distribution metrics of random samples against held-out meshes can."""
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.sample_distribution import distribution_report

    report = distribution_report(load_checkpoint(learned), load_dataset(learning_data), 60)
    gen, real = report["generated"], report["real"]
    # Measured on 60 random samples after 200 steps: COV 0.45, 1-NNA 0.61, MMD 16.5 mm; other
    # real meshes: 0.58, 0.50, 13.8 mm. Ten meshes near the mean would cover at most 10 / 60.
    assert gen["cov"] >= 0.3, gen
    assert gen["one_nna"] <= 0.75, gen
    assert gen["mmd_mm"] <= 1.5 * real["mmd_mm"], (gen, real)


def test_encoder_round_trip_of_a_trained_tiny_model(learned, learning_data):
    from rank3dgan.data import load_dataset

    model = load_checkpoint(learned)
    ds = load_dataset(learning_data)
    held = np.asarray(ds.verts[ds.mesh_split == 1][:32], np.float32)
    back = model.reconstruct(torch.from_numpy(held)).numpy()
    err_mm = np.linalg.norm(back - held, axis=-1).mean() * 1000
    # Against the spread of the data: the mean mesh is this far from held-out meshes.
    mean_mm = np.linalg.norm(held - held.mean(0), axis=-1).mean() * 1000
    assert err_mm < 0.6 * mean_mm, (err_mm, mean_mm)


def test_calibration_is_stored_and_applied(learned):
    state = read_checkpoint(learned)
    cal = SliderCalibration.from_state(state["calibration"])
    assert -1.0 <= float(cal.low[0]) < float(cal.high[0]) <= 1.0
    model = load_checkpoint(learned)
    raw = load_checkpoint(learned, calibrated=False)
    z = model.sample_latents(2, seed=0)
    r = torch.tensor([[-1.0], [1.0]])
    # The calibrated model at user r = -1/+1 is the raw one at G's r = low/high.
    g = torch.stack((cal.low, cal.high))
    torch.testing.assert_close(model.meshes(z, r), raw.meshes(z, g))
    # The preset's slider is on the real data's quantile scale: encoding reports the mesh's
    # measured position there (2 quantile - 1 of its scorer score), not E's guess.
    assert cal.scale == "quantile" and model.on_quantile_scale and not raw.on_quantile_scale
    verts = raw.meshes(z, g)
    torch.testing.assert_close(model.encode(verts)[1], model.scorer.position(verts).float())
    # Without the calibration, E's own r comes back as it is.
    assert raw.encode(verts)[1].shape == (2, 1)


def test_quantile_calibration_puts_the_median_sample_at_the_asked_quantile():
    from rank3dgan.trained.scorer import AttributeScorer
    from rank3dgan.training.calibration import fit_quantile_calibration

    # One vertex; the score is its x coordinate; real scores uniform on [-1.5, 1.5].
    scorer = AttributeScorer(torch.zeros(1, 3), torch.tensor([[[1.0, 0.0, 0.0]]]),
                             torch.linspace(-1.5, 1.5, 3001)[None], ("a",))  # fmt: skip

    def meshes(z, r):  # G's score is 3 r: G(+-1) overshoots the real range twice over
        return torch.cat((3 * r, z[:, :2]), 1)[:, None, :]

    cal, record = fit_quantile_calibration(meshes, scorer, 4, count=3, points=601, knots=21)
    assert cal.scale == "quantile" and record["attributes"][0]["reached"] == 1.0
    u = torch.linspace(-1, 1, 41)[:, None]
    q = 0.04 + 0.92 * (u + 1) / 2  # the 4th to the 96th percentile
    torch.testing.assert_close(cal.to_model(u), (-1.5 + 3 * q) / 3, atol=2e-3, rtol=0)
    torch.testing.assert_close(cal.to_user(cal.to_model(u)), u, atol=1e-4, rtol=0)
    # Beyond the slider's ends the map goes on linearly (a transfer to an extreme reference).
    beyond = torch.tensor([[1.05]])
    torch.testing.assert_close(cal.to_model(beyond), (-1.5 + 3 * (0.04 + 0.92 * 1.025)) / 3
                               * torch.ones(1, 1), atol=2e-3, rtol=0)  # fmt: skip
    # The scorer's quantile and position of meshes, and its level at quantiles.
    x = torch.tensor([[[-1.5, 0, 0]], [[0.0, 0, 0]], [[0.75, 0, 0]]])
    torch.testing.assert_close(scorer.quantile(x)[:, 0], torch.tensor([0.0, 0.5, 0.75]))
    expected = 2 * (torch.tensor([0.0, 0.5, 0.75]) - 0.04) / 0.92 - 1
    torch.testing.assert_close(scorer.position(x)[:, 0], expected)
    torch.testing.assert_close(scorer.level(torch.tensor([[0.25]])), torch.tensor([[-0.75]]))


def test_unreached_knots_are_spread_so_every_slider_move_moves_g():
    from rank3dgan.training.calibration import spread_unreached

    row = np.array([-1, -1, -0.5, 0, 0.2, 1, 1, 1.0])
    reached = np.array([0, 0, 1, 1, 1, 0, 0, 0], bool)
    out = spread_unreached(row, reached)
    np.testing.assert_allclose(out, [-1, -0.75, -0.5, 0, 0.2, 0.4667, 0.7333, 1], atol=1e-4)
    np.testing.assert_allclose(spread_unreached(np.full(5, 1.0), np.zeros(5, bool)),
                               np.linspace(-1, 1, 5))  # fmt: skip
    tied = spread_unreached(np.array([-1, -0.5, -0.5, 0.5, 1.0]), np.ones(5, bool))
    assert np.all(np.diff(tied) > 0)


def test_crossing_of_a_known_curve():
    t = np.linspace(-1, 1, 21)
    assert crossing(t, 3 * t, 1.5, "low") == pytest.approx(0.5)
    assert crossing(t, 3 * t, 1.5, "high") == pytest.approx(0.5)
    assert crossing(t, 3 * t, -9.0, "low") == -1.0  # already above at the start
    assert crossing(t, 3 * t, 9.0, "high") == 1.0  # never above
    wiggly = 3 * t + 0.2 * (np.arange(21) % 2)  # a running max makes it monotone
    assert crossing(t, wiggly, 1.5, "low") <= 0.5


def test_an_older_linear_calibration_loads_as_two_knots():
    """Checkpoints of the retired "score" scale store a linear map (low, high) only."""
    cal = SliderCalibration.from_state({"low": torch.tensor([-0.48]), "high": torch.tensor([0.48])})
    assert cal.scale == "score" and cal.user.tolist() == [-1.0, 1.0]
    r = torch.tensor([[-1.0], [0.3], [1.0]])
    torch.testing.assert_close(cal.to_model(r), torch.tensor([[-0.48], [0.144], [0.48]]))
    torch.testing.assert_close(cal.to_user(cal.to_model(r)), r)
