"""The distribution options of training: each shows in the dry run, refuses a combination it
cannot serve, and changes what it claims in a short run (minibatch std is in the coefficient
critic's forward pass, the coefficient critic trains and resumes exactly, the chart critic
skips the steps it should, the least-change penalty shrinks what r moves)."""

from __future__ import annotations

import json

import pytest
import torch

from rank3dgan.cli import main as cli_main
from rank3dgan.models.coefficient_critic import CoefficientCritic, minibatch_std
from rank3dgan.trained.config import TrainConfig, apply_overrides
from rank3dgan.training import TrainingError, get_preset, read_checkpoint, train

import tinymodels

QUICK = tinymodels.QUICK
COEF = dict(coefficient_critic_weight=1.0, coefficient_critic_steps=2)


@pytest.fixture(scope="module")
def lite(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    root = tmp_path_factory.mktemp("data")
    return prepare_dataset("anny-body-lite", root / "lite", n_meshes=40, n_pairs=40,
                           attributes=("weight",)).path  # fmt: skip


def test_minibatch_std_makes_the_score_depend_on_the_rest_of_the_batch():
    torch.manual_seed(0)
    x = torch.randn(6, 5)
    spread = torch.cat((x[:1], 3 * torch.randn(5, 5)))
    with_std = CoefficientCritic(5, 1, (16,), minibatch_std=True)
    without = CoefficientCritic(5, 1, (16,), minibatch_std=False)
    # The first sample is the same in both batches; only its companions differ.
    assert not torch.allclose(with_std(x).score[0], with_std(spread).score[0])
    torch.testing.assert_close(without(x).score[0], without(spread).score[0])
    # The rank head never sees the batch statistic.
    torch.testing.assert_close(with_std(x).rank[0], with_std(spread).rank[0])
    f = torch.randn(7, 3)
    expected = f.std(0, unbiased=False).mean()
    torch.testing.assert_close(minibatch_std(f), expected.expand(7, 1), atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="at least 2"):
        minibatch_std(f[:1])


def test_dry_run_shows_the_options(lite, tmp_path, capsys):
    args = ["train", "--preset", "cpu-body", "--data", str(lite), "--out", str(tmp_path / "r"),
            "--dry-run", "--set", "coefficient_critic_weight=0.5",
            "--set", "least_change_weight=0.05", "--set", "chart_critic_every=3",
            "--set", "coefficient_critic_steps=4",
            "--set", "coefficient_rank_weight=0.2"]  # fmt: skip
    assert cli_main(args) == 0
    config = json.loads(capsys.readouterr().out)["config"]
    assert config["coefficient_critic_weight"] == 0.5
    assert config["least_change_weight"] == 0.05 and config["chart_critic_every"] == 3
    assert config["coefficient_critic_steps"] == 4 and config["coefficient_rank_weight"] == 0.2
    # The CPU presets' quantile loss and (quantile-scale) slider calibration.
    assert config["quantile_weight"] == 1.0 and config["calibrate"] is True
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(generator_output="charts", coefficient_critic_weight=1.0), "basis coefficients"),
        (dict(generator_output="charts", least_change_weight=0.1), "least_change_weight=0"),
        (dict(generator_output="basis:8", least_change_weight=0.1), "pairs_share_z"),
        (dict(generator_output="basis:8", coefficient_rank_weight=0.1), "coefficient critic"),
        (dict(generator_output="basis:8", chart_critic_every=0), "chart_critic_every"),
        (dict(generator_output="basis:8", chart_critic_every=2), "without a critic"),
        (dict(generator_output="basis:8", coefficient_critic_weight=-1.0), ">= 0"),
        (dict(generator_output="charts", quantile_weight=1.0), "quantile_weight=0"),
        (dict(generator_output="basis:8", quantile_weight=-1.0), ">= 0"),
        (dict(adversarial_loss="hinge"), "adversarial_loss must be one of"),
        (dict(r1_weight=-1.0), "r1_weight"),
        (dict(generator_output="basis:8", latent_start="mixture:2"), "conditional:N"),
    ],
)
def test_combinations_it_cannot_serve_are_refused(fields, message):
    with pytest.raises(TrainingError, match=message):
        TrainConfig(**fields)


def test_coefficient_critic_trains_logs_and_resumes_exactly(lite, tmp_path):
    overrides = dict(QUICK, **COEF, least_change_weight=0.05, coefficient_rank_weight=0.5)
    train("cpu-body", lite, tmp_path / "straight", steps=4, overrides=overrides)
    train("cpu-body", lite, tmp_path / "split", steps=2, overrides=overrides)
    train("cpu-body", lite, tmp_path / "split", steps=4, overrides=overrides, resume=True)
    a = read_checkpoint(tmp_path / "straight" / "checkpoint-last.pt")
    b = read_checkpoint(tmp_path / "split" / "checkpoint-last.pt")
    assert a["coefficient_critic"] is not None
    for key in ("generator", "critic", "coefficient_critic", "optim_coefficient_critic"):
        flat_a = a[key] if key != "optim_coefficient_critic" else a[key]["state"][0]
        flat_b = b[key] if key != "optim_coefficient_critic" else b[key]["state"][0]
        for name, value in flat_a.items():
            assert torch.equal(torch.as_tensor(value), torch.as_tensor(flat_b[name])), (key, name)
    log = (tmp_path / "straight" / "log.jsonl").read_text()
    records = [json.loads(x) for x in log.splitlines()]
    last = [r for r in records if "loss/coef_critic" in r][-1]
    for key in ("loss/coef_gp", "loss/coef_rank_real", "loss/coef_generator",
                "loss/coef_rank_fake", "loss/least_change"):  # fmt: skip
        assert key in last and last[key] == last[key], key  # present, not NaN


def test_chart_critic_works_every_nth_step_only(lite, tmp_path):
    overrides = dict(QUICK, **COEF, chart_critic_every=2)
    before = None
    train("cpu-body", lite, tmp_path / "one", steps=1, overrides=overrides)
    before = read_checkpoint(tmp_path / "one" / "checkpoint-last.pt")["critic"]
    train("cpu-body", lite, tmp_path / "two", steps=2, overrides=overrides)
    after_two = read_checkpoint(tmp_path / "two" / "checkpoint-last.pt")["critic"]
    # Step 0 trains the chart critic, step 1 does not: its weights after 2 steps are those
    # after 1; the generator's chart-critic terms are logged on step 0 only.
    for name, value in before.items():
        assert torch.equal(value, after_two[name]), name
    records = [json.loads(x) for x in (tmp_path / "two" / "log.jsonl").read_text().splitlines()]
    by_step = {r["step"]: r for r in records if "loss/generator" in r}
    assert "loss/rank_fake" in by_step[1] and "loss/rank_fake" not in by_step[2]
    assert "loss/coef_generator" in by_step[1] and "loss/coef_generator" in by_step[2]


def test_least_change_penalty_shrinks_what_r_moves(lite, tmp_path):
    moved = {}
    for weight in (0.0, 5.0):
        overrides = dict(QUICK, **COEF, least_change_weight=weight, lr_generator=1e-2)
        run = tmp_path / f"lc{weight}"
        train("cpu-body", lite, run, steps=30, overrides=overrides)
        from rank3dgan.trained import load_checkpoint

        model = load_checkpoint(run / "checkpoint-last.pt", calibrated=False)
        z = model.sample_latents(32, seed=1)
        with torch.no_grad():
            delta = model.meshes(z, 1.0) - model.meshes(z, -1.0)  # (32, V, 3)
        moved[weight] = float(delta.norm(dim=-1).mean())
    assert moved[5.0] < 0.5 * moved[0.0], moved


def test_the_gaussian_start_starts_g_as_the_gaussian_on_the_coefficients(lite, tmp_path):
    from rank3dgan.trained import load_checkpoint

    spread = {}
    for skip in (False, True):
        overrides = dict(QUICK, latent_dim=48, latent_start="gaussian" if skip else "none")
        run = tmp_path / f"skip{skip}"
        train("cpu-body", lite, run, steps=1, overrides=overrides)
        model = load_checkpoint(run / "checkpoint-last.pt", calibrated=False)
        assert model.generator.config.latent_skip is skip
        z = model.sample_latents(400, seed=0)
        with torch.no_grad():
            c = model.generator(z, torch.zeros(400, 1)).coefficients  # (400, K)
        spread[skip] = c.std(0)
    # With the skip every whitened coefficient z reaches (all 35: latent_dim 48 > K) has
    # about the data's unit spread at once.
    assert len(spread[True]) == 35
    assert float(spread[True].min()) > 0.8 and float(spread[True].max()) < 1.25
    assert float(spread[False].mean()) < 0.5
    with pytest.raises(TrainingError, match="latent_start"):
        TrainConfig(generator_output="charts", latent_start="gaussian", chart_critic_every=2,
                    coefficient_critic_weight=1.0)  # fmt: skip


def test_the_quantile_loss_puts_g_at_the_asked_quantiles(lite, tmp_path):
    """30 fast steps with the quantile loss bring the scorer's score of G(z, r) much closer to
    the real quantile (r + 1) / 2 than 30 steps without it."""
    from rank3dgan.data import load_dataset
    from rank3dgan.trained import load_checkpoint
    from rank3dgan.training.slider import dataset_scorer
    from rank3dgan.training.steps import quantile_loss

    scorer = dataset_scorer(load_dataset(lite), ("weight",))
    error = {}
    for weight in (0.0, 5.0):
        overrides = dict(QUICK, **COEF, quantile_weight=weight, lr_generator=1e-2)
        run = tmp_path / f"q{weight}"
        path = train("cpu-body", lite, run, steps=30, overrides=overrides)
        model = load_checkpoint(path, calibrated=False)
        z = model.sample_latents(64, seed=5)
        r = torch.linspace(-1, 1, 64)[:, None]
        with torch.no_grad():
            error[weight] = float(quantile_loss(scorer, model.generator_meshes(z, r), r))
    assert error[5.0] < 0.5 * error[0.0], error
    log = (tmp_path / "q5.0" / "log.jsonl").read_text()
    assert any("loss/quantile" in line for line in log.splitlines())


@pytest.mark.parametrize("start", ["marginals", "conditional:2"])
def test_latent_start_is_fitted_to_the_training_coefficients_and_resumes(lite, tmp_path, start):
    """After one step G's start is the fit to the real coefficients (not the unfitted default;
    the conditional start's with the run's real-data scores), it travels in the checkpoint,
    and a resumed run keeps it."""
    from rank3dgan.data import load_dataset
    from rank3dgan.models.latent_start import LatentStart
    from rank3dgan.trained import load_checkpoint

    overrides = dict(QUICK, latent_dim=48, latent_start=start)
    run = tmp_path / "run"
    train("cpu-body", lite, run, steps=1, overrides=overrides)
    model = load_checkpoint(run / "checkpoint-last.pt", calibrated=False)
    G = model.generator
    assert G.config.latent_start == start and G.start.kind == start.split(":")[0]
    dataset = load_dataset(lite)
    verts = torch.as_tensor(dataset.verts[dataset.mesh_split == 0], dtype=torch.float32)
    basis = read_checkpoint(run / "checkpoint-last.pt")["basis"]
    from rank3dgan.models.basis import LinearBasis

    coefficients = LinearBasis.from_state(basis).coefficients(verts)
    names = model.attribute_names
    scores = None
    if start.startswith("conditional"):
        from rank3dgan.training.slider import dataset_scorer

        scores = dataset_scorer(dataset, names).score(verts)
    expected = LatentStart(start, 35, len(names)).fit(coefficients, seed=0, scores=scores)
    for name, value in expected.state_dict().items():
        torch.testing.assert_close(G.start.state_dict()[name], value, atol=1e-4, rtol=1e-4)
    train("cpu-body", lite, run, steps=2, overrides=overrides, resume=True)
    resumed = load_checkpoint(run / "checkpoint-last.pt", calibrated=False).generator
    for name, value in expected.state_dict().items():
        torch.testing.assert_close(resumed.start.state_dict()[name], value, atol=1e-4, rtol=1e-4)
    # latent_start=none is no start and no skip (what an older `--set latent_skip=false` or a
    # stored latent_skip false becomes, whatever start the preset names).
    plain = TrainConfig(generator_output="basis:8")
    g = plain.model(1, 64, "disk", 1).generator
    assert plain.latent_start == "none" and g.latent_start == "gaussian" and not g.latent_skip
    assert apply_overrides(get_preset("cpu-body"), {"latent_skip": False}).latent_start == "none"
    with pytest.raises(TrainingError, match="conditional:N"):
        TrainConfig(generator_output="basis:8", latent_start="mix")


def test_non_saturating_loss_with_r1_trains_both_critics_and_logs(lite, tmp_path):
    overrides = dict(QUICK, **COEF, adversarial_loss="non-saturating", r1_weight=2.0)
    train("cpu-body", lite, tmp_path / "ns", steps=3, overrides=overrides)
    records = [json.loads(x) for x in (tmp_path / "ns" / "log.jsonl").read_text().splitlines()]
    last = [r for r in records if "loss/coef_critic" in r][-1]
    # The logistic losses are positive (a Wasserstein estimate has no sign); R1 is >= 0.
    for key in ("loss/wgan", "loss/coef_wgan", "loss/generator"):
        assert last[key] > 0, key
    assert last["loss/gp"] >= 0 and last["loss/coef_gp"] >= 0
    wgan = tmp_path / "wgan"
    train("cpu-body", lite, wgan, steps=3, overrides=dict(QUICK, **COEF))
    a = read_checkpoint(tmp_path / "ns" / "checkpoint-last.pt")["coefficient_critic"]
    b = read_checkpoint(wgan / "checkpoint-last.pt")["coefficient_critic"]
    assert any(not torch.equal(a[k], b[k]) for k in a)  # the loss is not ignored


def test_calibration_codes_is_how_many_codes_the_calibration_measures(lite, tmp_path, capsys,
                                                                     monkeypatch):  # fmt: skip
    args = ["train", "--preset", "cpu-body", "--data", str(lite), "--out", str(tmp_path / "d"),
            "--dry-run", "--set", "calibration_codes=5"]  # fmt: skip
    assert cli_main(args) == 0
    assert json.loads(capsys.readouterr().out)["config"]["calibration_codes"] == 5
    with pytest.raises(TrainingError, match="calibration_codes must be >= 1"):
        TrainConfig(calibration_codes=0)
    # A short run: the slider's calibration draws that many codes for each value of G's r.
    from rank3dgan.training import slider

    seen = []
    real = slider.fit_quantile_calibration

    def spy(meshes, scorer, latent_dim, device="cpu", count=64, **kw):
        seen.append(count)
        calls = []

        def counting(z, r):
            calls.append(len(z))
            return meshes(z, r)

        out = real(counting, scorer, latent_dim, device, count=count, **kw)
        seen.append(set(calls))
        return out

    monkeypatch.setattr(slider, "fit_quantile_calibration", spy)
    train(
        "cpu-body",
        lite,
        tmp_path / "r",
        steps=1,
        overrides={**QUICK, "calibrate": True, "calibration_codes": 3},
    )
    assert seen == [3, {3}]
    # `rank3dgan calibrate --codes N` refits with N codes and stores the choice.
    seen.clear()
    ckpt, out = tmp_path / "r" / "checkpoint-last.pt", tmp_path / "recalibrated.pt"
    args = ["calibrate", str(ckpt), str(out), "--data", str(lite)]
    assert cli_main([*args, "--codes", "7"]) == 0
    assert seen == [7, {7}]
    assert read_checkpoint(out)["config"]["calibration_codes"] == 7
    capsys.readouterr()
    assert cli_main([*args, "--codes", "0", "--overwrite"]) != 0
    assert "codes must be >= 1" in capsys.readouterr().err
    assert read_checkpoint(out)["config"]["calibration_codes"] == 7  # left as it was
