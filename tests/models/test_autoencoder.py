"""The decoder head of the arms issue (``generator_output=decoder:D``): the autoencoder starts
as PCA and beats it on held-out anny-arms meshes; the option shows in the dry run, refuses bad
sizes, and a short run keeps the decoder frozen (the checkpoint's decoder is the one fitted
before the GAN, in G and in its moving average) and resumes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rank3dgan.cli import main as cli_main
from rank3dgan.models.autoencoder import CoefficientAutoencoder, fit_autoencoder
from rank3dgan.models.basis import LinearBasis
from rank3dgan.trained.config import TrainConfig
from rank3dgan.training import TrainingError, read_checkpoint, train

import tinymodels

QUICK = dict(
    tinymodels.QUICK,
    generator_output="decoder:4",
    decoder_basis_size=16,
    decoder_widths=(32,),
    decoder_steps=300,
)


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    root = tmp_path_factory.mktemp("data")
    return prepare_dataset("anny-arms", root / "arms", n_meshes=400, n_pairs=100,
                           attributes=("raised_arms",), source_options={"lite": True})  # fmt: skip


def test_an_untrained_autoencoder_is_pca_at_its_code_size():
    torch.manual_seed(0)
    ae = CoefficientAutoencoder(10, 3, (16,))
    c = torch.randn(5, 10)
    expected = torch.cat((c[:, :3], torch.zeros(5, 7)), dim=1)
    torch.testing.assert_close(ae(c), expected)
    torch.testing.assert_close(ae.encode(c), c[:, :3])
    with pytest.raises(ValueError, match="code size"):
        CoefficientAutoencoder(4, 5)


def test_the_decoder_reconstructs_held_out_arms_better_than_pca(arms):
    v = torch.from_numpy(np.array(arms.verts, np.float32))
    train_ = torch.from_numpy(arms.mesh_split == 0)
    basis = LinearBasis.fit(v[train_], 32)
    ct, ch = basis.coefficients(v[train_]), basis.coefficients(v[~train_])
    ae, fit = fit_autoencoder(ct, basis.std, v.shape[1], 8, (128, 128), steps=1500, holdout=ch)
    # Measured on 360 training / 40 held-out meshes: 2.48 mm held-out (1.15 mm train) against
    # PCA-8's 4.56 mm; on anny-arms lite 3000 with 3,000 steps: 1.11 mm against 4.45 mm.
    assert fit.holdout_mm < 0.7 * fit.pca_holdout_mm, fit
    assert fit.holdout_mm < 3.0, fit
    # The reported error is the per-vertex RMS of the meshes themselves.
    rec = basis.meshes(ae(ch))
    rms = ((rec - v[~train_]) ** 2).sum(-1).mean(-1).sqrt() * 1000
    ceiling = ((basis.meshes(ch) - v[~train_]) ** 2).sum(-1).mean(-1).sqrt() * 1000
    assert float(rms.mean()) < fit.holdout_mm + float(ceiling.mean()) + 1e-3
    # Standardised codes: zero mean, unit std on the training meshes.
    codes = ae.encode(ct)
    torch.testing.assert_close(codes.mean(0), torch.zeros(8), atol=1e-4, rtol=0)
    torch.testing.assert_close(codes.std(0), torch.ones(8), atol=1e-4, rtol=0)


def test_dry_run_shows_the_decoder_and_refuses_bad_sizes(arms, tmp_path, capsys):
    args = ["train", "--preset", "cpu-body", "--data", str(arms.path), "--out",
            str(tmp_path / "r"), "--dry-run", "--set", "generator_output=decoder:8",
            "--set", "attributes=raised_arms"]  # fmt: skip
    assert cli_main(args) == 0
    resolved = json.loads(capsys.readouterr().out)
    assert resolved["config"]["generator_output"] == "decoder:8"
    g = resolved["model_config"]["generator"]
    assert g["output"] == "basis" and g["code_size"] == 8 and g["basis_size"] == 64
    for bad, message in (("decoder:0", "decoder:D"), ("decoder:x", "decoder:D"),
                         ("decoder:80", "at most")):  # fmt: skip
        with pytest.raises(TrainingError, match=message):
            TrainConfig(generator_output=bad, normalization="residual")


def test_a_short_run_keeps_the_fitted_decoder_frozen_and_resumes(arms, tmp_path):
    from rank3dgan.trained.model import load_checkpoint

    overrides = dict(QUICK, attributes=("raised_arms",))
    path = train("cpu-body", arms.path, tmp_path / "run", steps=4, overrides=overrides,
                 progress=False)  # fmt: skip
    state = read_checkpoint(path)
    assert state["decoder_fit"]["steps"] == 300 and state["decoder_fit"]["holdout_mm"] > 0
    # The same fit, redone: the decoder the GAN used is exactly the one fitted first.
    v = torch.from_numpy(np.array(arms.verts, np.float32))
    train_ = torch.from_numpy(arms.mesh_split == 0)
    basis = LinearBasis.fit(v[train_], 16)
    ae, _ = fit_autoencoder(basis.coefficients(v[train_]), basis.std, v.shape[1], 4, (32,),
                            steps=300, seed=0)  # fmt: skip
    for key, value in ae.state_dict().items():
        for net in ("generator", "generator_ema"):
            torch.testing.assert_close(state[net][f"decoder.{key}"], value, msg=f"{net} {key}")
    # G's coefficients are the decoder's image of its codes.
    model = load_checkpoint(path)
    z = model.sample_latents(3, seed=1)
    r = torch.zeros(3, 1)
    out = model.generator(z, r)
    code = model.generator.mlp(torch.cat((z, r), 1))
    # latent_skip of the preset: its start is fitted to the real meshes' codes.
    from rank3dgan.models.latent_start import LatentStart

    with torch.no_grad():
        codes = ae.encode(basis.coefficients(v[train_]))
    start = LatentStart(model.config.latent_start, 4).fit(codes, seed=0)
    for key, value in start.state_dict().items():
        torch.testing.assert_close(model.generator.start.state_dict()[key], value)
    code = torch.cat((code[:, :4] + start(z), code[:, 4:]), 1)
    # less the mean offset the preset fits after the GAN (training.recentre)
    offset = state["coefficient_offset"]
    assert offset is not None and float(offset.abs().max()) > 0
    torch.testing.assert_close(out.coefficients, model.generator.decoder.decode(code) - offset)
    # Resume continues without refitting (the decoder comes from the checkpoint).
    resumed = train("cpu-body", arms.path, tmp_path / "run", steps=6, overrides=overrides,
                    resume=True, progress=False)  # fmt: skip
    later = read_checkpoint(resumed)
    assert later["step"] == 6 and later["decoder_fit"] == state["decoder_fit"]
    torch.testing.assert_close(later["generator"]["decoder.dec_linear.weight"],
                               state["generator"]["decoder.dec_linear.weight"])  # fmt: skip
