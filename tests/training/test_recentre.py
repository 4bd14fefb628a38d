"""Re-centring a trained basis generator (training.recentre): the fitted offset recovers a
planted bias exactly, puts G's mean sample on the real mean, and travels with the checkpoint
through export, load and `rank3dgan calibrate`."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.cli import main as cli_main
from rank3dgan.models.basis import LinearBasis
from rank3dgan.trained.config import TrainConfig
from rank3dgan.training import TrainingError, read_checkpoint, train
from rank3dgan.training.recentre import fit_offset

import tinymodels

QUICK = {**tinymodels.QUICK, "calibrate": True, "calibration_codes": 3}


@pytest.fixture(scope="module")
def lite(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    root = tmp_path_factory.mktemp("data")
    return prepare_dataset("anny-body-lite", root / "lite", n_meshes=40, n_pairs=40,
                           attributes=("weight",)).path  # fmt: skip


@pytest.fixture(scope="module")
def run(lite, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    return train("cpu-body", lite, out, steps=2, overrides={**QUICK, "recentre": True})


def real_coefficients(lite, state) -> torch.Tensor:
    from rank3dgan.data import load_dataset

    dataset = load_dataset(lite)
    verts = torch.from_numpy(np.asarray(dataset.verts[dataset.mesh_split == 0], np.float32))
    return LinearBasis.from_state(state["basis"]).coefficients(verts)


def mean_coefficients(generator, seed: int, count: int = 4096) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(count, generator.config.latent_dim, generator=g)
    r = torch.rand(count, 1, generator=g) * 2 - 1
    with torch.no_grad():
        return generator.coefficients(z, r).double().mean(0)


def test_the_offset_puts_the_mean_sample_on_the_real_mean(lite, run):
    from rank3dgan.trained import load_checkpoint

    state = read_checkpoint(run)
    assert state["config"]["recentre"] is True
    model = load_checkpoint(run)
    G = model.generator
    torch.testing.assert_close(G.coefficient_offset, state["coefficient_offset"])
    real = real_coefficients(lite, state).double().mean(0)
    # Over the draws it was fitted on (seed 0, 4096), exactly; over fresh ones, within the
    # Monte-Carlo error of a 4096-sample mean.
    torch.testing.assert_close(mean_coefficients(G, 0), real, atol=1e-5, rtol=0)
    fresh = mean_coefficients(G, 1) - real
    sd = G.coefficients(torch.randn(4096, G.config.latent_dim), torch.rand(4096, 1) * 2 - 1).std(0)
    assert (fresh.abs() <= 5 * sd.double() / 64).all()
    # The record's displacement is the offset's mesh, and the meshes move by exactly it.
    shift = torch.einsum("k,kvc->vc", G.coefficient_offset, G.mesh_basis)
    rec = state["coefficient_offset_record"]
    assert rec["mean_vertex_shift_mm"] == pytest.approx(float(shift.norm(dim=1).mean()) * 1000)
    z, r = torch.randn(3, G.config.latent_dim), torch.zeros(3, 1)
    with torch.no_grad():
        moved = G(z, r).verts
        offset = G.coefficient_offset.clone()
        G.coefficient_offset.zero_()
        raw = G(z, r).verts
        G.coefficient_offset.copy_(offset)
    torch.testing.assert_close(raw - moved, shift.expand_as(raw), atol=1e-6, rtol=0)


def test_a_planted_bias_is_recovered_exactly(lite, run):
    from rank3dgan.trained import load_checkpoint

    state = read_checkpoint(run)
    G = load_checkpoint(run).generator
    real = real_coefficients(lite, state)
    before, _ = fit_offset(G, real, 1, count=512, seed=3)
    with torch.no_grad():
        G.mlp[-1].bias[5] += 0.75  # every sample's coefficient 5 moves by 0.75
    after, record = fit_offset(G, real, 1, count=512, seed=3)
    planted = torch.zeros_like(before)
    planted[5] = 0.75
    torch.testing.assert_close(after - before, planted, atol=1e-5, rtol=0)
    assert record["count"] == 512
    # The fit ignores the offset the generator already carries.
    G.coefficient_offset.copy_(torch.randn_like(before))
    again, _ = fit_offset(G, real, 1, count=512, seed=3)
    torch.testing.assert_close(again, after)


def test_the_offset_travels_with_export_and_calibrate(lite, run, tmp_path, capsys):
    from rank3dgan.trained import export_model, load_checkpoint

    state = read_checkpoint(run)
    slim = export_model(run, tmp_path / "slim.pt", half=True)
    torch.testing.assert_close(read_checkpoint(slim)["coefficient_offset"],
                               state["coefficient_offset"])  # fmt: skip
    z = torch.randn(2, 8)
    with_offset = load_checkpoint(slim).meshes(z, 0.0)
    # --no-recentre drops it (and re-calibrates on the raw G); --recentre fits it again.
    args = ["calibrate", str(slim), "--data", str(lite)]
    assert cli_main([*args[:2], str(tmp_path / "raw.pt"), *args[2:], "--no-recentre"]) == 0
    raw = read_checkpoint(tmp_path / "raw.pt")
    assert raw["coefficient_offset"] is None and raw["config"]["recentre"] is False
    G = load_checkpoint(tmp_path / "raw.pt").generator
    assert float(G.coefficient_offset.abs().max()) == 0.0
    capsys.readouterr()
    assert cli_main([*args[:2], str(tmp_path / "again.pt"), *args[2:], "--recentre"]) == 0
    assert "re-centred G: its samples' mean moved" in capsys.readouterr().out
    again = read_checkpoint(tmp_path / "again.pt")
    torch.testing.assert_close(again["coefficient_offset"], state["coefficient_offset"],
                               atol=2e-3, rtol=0)  # half-precision weights  # fmt: skip
    assert not torch.equal(with_offset, load_checkpoint(tmp_path / "raw.pt").meshes(z, 0.0))


def test_a_chart_generator_refuses_recentre(lite, tmp_path, capsys):
    with pytest.raises(TrainingError, match="recentre"):
        TrainConfig(generator_output="charts", recentre=True)
    args = ["train", "--preset", "cpu-body-charts", "--data", str(lite), "--out",
            str(tmp_path / "c"), "--dry-run", "--set", "recentre=true"]  # fmt: skip
    assert cli_main(args) != 0
    assert "--set recentre=false" in capsys.readouterr().err
