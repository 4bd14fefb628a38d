"""``make demo`` generates from the shipped models that exist; ``make demo-train`` prepares,
trains the body-weight-cpu preset and generates (here shrunk to a few steps)."""

from __future__ import annotations

import shutil

from rank3dgan.demo import run_generation_demo, run_train_demo


def test_generation_demo_uses_the_models_that_exist(tiny_checkpoint, tmp_path, capsys):
    models = tmp_path / "models"
    models.mkdir()
    assert run_generation_demo(tmp_path / "none", models) == []
    assert "not trained yet" in capsys.readouterr().out
    shutil.copy(tiny_checkpoint, models / "body-weight-cpu.pt")
    written = run_generation_demo(tmp_path / "demo", models)
    assert written == [tmp_path / "demo" / "body-weight"]
    assert len(list(written[0].glob("*-weight*.obj"))) == 21
    assert (written[0] / "grid.png").is_file() and (written[0] / "latents.json").is_file()
    out = capsys.readouterr().out
    assert "face-happy-cpu.pt is not trained yet" in out and str(written[0]) in out


def test_a_model_of_many_sliders_gets_a_sweep_of_each_and_one_picture(
    tiny_checkpoint, tmp_path, capsys
):
    from PIL import Image

    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_checkpoint, models / "face-expressions-cpu.pt")  # ranks weight and height
    (written,) = run_generation_demo(tmp_path / "demo", models)
    assert written == tmp_path / "demo" / "face-expressions"
    for attribute in ("weight", "height"):
        assert len(list((written / attribute).glob(f"*-{attribute}*.obj"))) == 7
        assert (written / attribute / "grid.png").is_file()
    with (
        Image.open(written / "sweeps.png") as sheet,
        Image.open(written / "weight" / "grid.png") as one,
    ):
        assert sheet.width == one.width and sheet.height > 2 * one.height  # two rows and labels
    assert "2 sweeps of face-expressions-cpu.pt (weight, height)" in capsys.readouterr().out


def test_train_demo_prepares_trains_and_generates(tmp_path):
    tiny = dict(
        latent_dim=8, batch_size=4, pair_batch_size=2, encoder_steps=1, eval_every=100,
        sample_every=0, sample_count=1, sweep_points=2, generator_widths=(8, 8, 8, 8),
        calibration_codes=8,
    )  # fmt: skip
    out = run_train_demo(tmp_path / "dt", steps=2, meshes=40, pairs=40, overrides=tiny)
    assert out == tmp_path / "dt" / "weight" and (out / "grid.png").is_file()
    assert (tmp_path / "dt" / "run" / "checkpoint-last.pt").is_file()
    assert len(list(out.glob("*.obj"))) == 21
