"""Training smoke tests (issue 4): every preset shrunk to a few steps on tiny anny data trains,
saves, resumes and generates; resume is exact; a killed run resumes; bad arguments get clear
errors; two gloo processes under torchrun train together.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from rank3dgan.cli import main as cli_main
from rank3dgan.training import (
    TRAIN_PRESETS,
    TrainingError,
    load_checkpoint,
    parse_overrides,
    read_checkpoint,
    train,
)

QUICK = dict(
    latent_dim=8,
    batch_size=4,
    pair_batch_size=2,
    encoder_steps=1,
    log_every=1,
    eval_every=2,
    sample_every=0,
    checkpoint_every=2,
    sample_count=1,
    sweep_points=2,
    calibration_codes=4,  # the chart heads decode every code: 64 took 41 s of a 47 s test
)


def shrunk(preset: str, **extra) -> dict:
    """A preset's overrides for a few thousand parameters: 8 channels at every resolution."""
    n = TRAIN_PRESETS[preset].chart_size
    return dict(QUICK, generator_widths=(8,) * (n.bit_length() - 2), **extra)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    root = tmp_path_factory.mktemp("data")
    made = {}
    for name, source, attrs in (
        ("lite", "anny-body-lite", ("weight",)),
        ("body", "anny-body", ("weight",)),
        ("face", "anny-face", ("happy",)),
    ):
        ds = prepare_dataset(source, root / name, n_meshes=40, n_pairs=40, attributes=attrs)
        made[name] = ds.path
    return made


DATA_OF = {
    "cpu-body": "lite",
    "cpu-body-uncond": "lite",
    "cpu-face": "face",
    "paper-body64": "body",
    "paper-face128": "face",
    "cpu-body-charts": "lite",
    "paper-body64-residual": "body",
}


@pytest.mark.parametrize("preset", list(DATA_OF))
def test_preset_trains_saves_resumes_and_generates(preset, datasets, tmp_path):
    run = tmp_path / "run"
    extra = {"landmark_start_epoch": 0} if preset == "paper-body64" else {}
    if preset == "paper-body64-residual":  # landmark layer on deviations + mean chart
        preset = "paper-body64"
        extra = {"landmark_start_epoch": 0, "normalization": "residual"}
    if preset == "cpu-body" and not extra:
        extra["sample_every"] = 2  # one preset renders its r sweep (numba compile, seconds)
    overrides = shrunk(preset, **extra)
    path = train(preset, datasets[DATA_OF[preset]], run, steps=2, overrides=overrides)
    assert path == run / "checkpoint-last.pt"
    config = json.loads((run / "config.json").read_text())
    assert config["preset"] == preset and config["total_steps"] == 2
    records = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in records if "loss/critic" in r] == [1, 2]
    assert bool(list(run.glob("samples/*.png"))) == ("sample_every" in extra)
    train(preset, datasets[DATA_OF[preset]], run, steps=3, overrides=overrides, resume=True)
    state = read_checkpoint(run / "checkpoint-last.pt")
    assert state["step"] == 3 and state["encoder_step"] == 1

    model = load_checkpoint(run / "checkpoint-last.pt")
    a = model.num_attributes
    assert a == (0 if preset.endswith("uncond") else 1)
    z = model.sample_latents(3, seed=0)
    r = torch.linspace(-1, 1, 3)[:, None].expand(3, a)
    charts = model.generate(z, r)
    k = model.structure.n_charts
    assert charts.shape == (3, k, 3, model.chart_size, model.chart_size)
    verts = model.meshes(z, r)
    assert verts.shape == (3, len(model.template_verts), 3) and torch.isfinite(verts).all()
    assert model.faces.max() < verts.shape[1]
    real = torch.from_numpy(np.asarray(model.template_verts, dtype=np.float32))[None]
    z_e, r_e = model.encode(real, refine_steps=2)  # the refinement runs; its size is elsewhere
    assert z_e.shape == (1, 8) and r_e.shape == (1, a)
    assert model.rank(real).shape == (1, a)
    assert torch.equal(model.generate(z, r), charts)  # eval mode: deterministic
    if preset == "cpu-body":
        _check_export(run / "checkpoint-last.pt", model, z, r, tmp_path)


def _check_export(path: Path, model, z, r, tmp_path: Path) -> None:
    """A slim export is smaller and generates exactly what the full checkpoint does."""
    from rank3dgan.trained import export_model

    slim = export_model(path, tmp_path / "slim.pt", {"command": "test"})
    assert slim.stat().st_size < path.stat().st_size
    assert "optim_generator" not in read_checkpoint(slim) and read_checkpoint(slim)["info"]
    assert torch.equal(load_checkpoint(slim).meshes(z, r), model.meshes(z, r))
    half = export_model(path, tmp_path / "half.pt", half=True)
    assert half.stat().st_size < slim.stat().st_size
    again = load_checkpoint(half).meshes(z, r)
    assert torch.equal(again, load_checkpoint(half).meshes(z, r))  # deterministic after the cast
    assert (again - model.meshes(z, r)).abs().max() < 0.05  # float16 weights: within 5 cm


def test_resume_gives_the_same_weights_as_an_uninterrupted_run(datasets, tmp_path):
    overrides = shrunk("cpu-body", encoder_steps=0, eval_every=100)
    data = datasets["lite"]
    train("cpu-body", data, tmp_path / "straight", steps=4, overrides=overrides)
    train("cpu-body", data, tmp_path / "split", steps=2, overrides=overrides)
    train("cpu-body", data, tmp_path / "split", steps=4, overrides=overrides, resume=True)
    a = read_checkpoint(tmp_path / "straight" / "checkpoint-last.pt")
    b = read_checkpoint(tmp_path / "split" / "checkpoint-last.pt")
    assert a["step"] == b["step"] == 4
    for key in ("generator", "generator_ema", "critic"):
        for name, value in a[key].items():
            assert torch.equal(value, b[key][name]), (key, name)


def _cli_args(data: Path, run: Path, steps: int, overrides: dict) -> list[str]:
    args = ["train", "--preset", "cpu-body", "--data", str(data), "--out", str(run)]
    args += ["--steps", str(steps)]
    for key, value in overrides.items():
        text = ",".join(map(str, value)) if isinstance(value, tuple) else str(value)
        args += ["--set", f"{key}={text}"]
    return args


def test_killed_run_resumes_to_the_same_step_count(datasets, tmp_path, capsys):
    run = tmp_path / "run"
    overrides = shrunk("cpu-body", checkpoint_every=1, eval_every=1000, encoder_steps=0)
    cmd = [sys.executable, "-m", "rank3dgan", *_cli_args(datasets["lite"], run, 500, overrides)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    ckpt = run / "checkpoint-last.pt"
    deadline = time.time() + 60
    try:
        while time.time() < deadline and proc.poll() is None:
            if ckpt.exists() and read_checkpoint(ckpt)["step"] >= 3:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    killed_at = read_checkpoint(ckpt)["step"]  # loads: never a torn file
    assert killed_at >= 3
    final = killed_at + 2
    assert cli_main([*_cli_args(datasets["lite"], run, final, overrides), "--resume"]) == 0
    assert read_checkpoint(ckpt)["step"] == final
    last = capsys.readouterr().out.splitlines()[-1]  # the final line covers both phases
    assert last.startswith(f"wrote {ckpt}: {final} GAN + 0 encoder steps in ")
    assert not list(run.glob(".checkpoint-last.pt.*"))
    steps = [json.loads(x)["step"] for x in (run / "log.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and steps[-1] == final


def test_bad_arguments_get_clear_errors(datasets, tmp_path, capsys):
    lite = datasets["lite"]
    with pytest.raises(TrainingError, match="unknown preset 'nope'"):
        train("nope", lite, tmp_path / "a")
    with pytest.raises(TrainingError, match=r"not \['height'\]"):
        train("cpu-body", lite, tmp_path / "a", overrides={"attributes": ("height",)})
    with pytest.raises(TrainingError, match="power of two"):
        train("cpu-body", lite, tmp_path / "a", overrides={"chart_size": 48})
    with pytest.raises(TrainingError, match="unknown config field"):
        train("cpu-body", lite, tmp_path / "a", overrides={"bogus": 1})
    with pytest.raises(TrainingError, match="needs 4 widths|widths"):
        train("cpu-body", lite, tmp_path / "a", overrides={"chart_size": 64})
    run = tmp_path / "run"
    overrides = shrunk("cpu-body", encoder_steps=0)
    train("cpu-body", lite, run, steps=1, overrides=overrides)
    with pytest.raises(TrainingError, match="--resume"):
        train("cpu-body", lite, run, steps=2, overrides=overrides)
    with pytest.raises(TrainingError, match=r"another config \(lr_critic"):
        train("cpu-body", lite, run, steps=2, resume=True, overrides={**overrides,
              "lr_critic": 1e-3})  # fmt: skip
    with pytest.raises(TrainingError, match="another config"):
        train("cpu-body-uncond", lite, run, steps=2, resume=True, overrides=overrides)
    code = cli_main(["train", "--preset", "cpu-body", "--data", str(lite), "--set", "chart_size=6"])
    assert code == 2 and "error: chart_size must be a power of two" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(TrainingError, match="unreadable checkpoint"):
        load_checkpoint(bad)


def test_resume_treats_fields_a_checkpoint_lacks_as_defaults(tmp_path):
    from rank3dgan.training.config import config_to_dict, get_preset
    from rank3dgan.training.resume import check_resumable

    def resolved(config):
        return {"preset": "cpu-body", "config": config, "dataset": {"content_hash": "abc"}}

    new = config_to_dict(get_preset("cpu-body"))
    old = {k: v for k, v in new.items() if k != "calibration_codes"}  # written before the field
    check_resumable({"resolved": resolved(old)}, resolved(new), tmp_path / "c.pt")
    with pytest.raises(TrainingError, match=r"calibration_codes: 1024 -> 64"):
        check_resumable(
            {"resolved": resolved(old)}, resolved({**new, "calibration_codes": 64}), tmp_path
        )
    # A run written before options were retired resumes when it left them off, and is refused,
    # naming the option, when it used one.
    retired = {**new, "rank_gp_weight": 0.0, "latent_skip": True, "minibatch_std": True}
    check_resumable({"resolved": resolved(retired)}, resolved(new), tmp_path / "c.pt")
    with pytest.raises(TrainingError, match="rank_gp_weight=1.0 uses a retired option"):
        used = {**retired, "rank_gp_weight": 1.0}
        check_resumable({"resolved": resolved(used)}, resolved(new), tmp_path / "c.pt")


def test_dry_run_prints_the_resolved_config(datasets, tmp_path, capsys):
    code = cli_main(["train", "--preset", "paper-body64", "--data", str(datasets["body"]),
                     "--out", str(tmp_path / "r"), "--dry-run"])  # fmt: skip
    assert code == 0
    resolved = json.loads(capsys.readouterr().out)
    from rank3dgan.data.source import load_structure_file

    shipped = load_structure_file("anny-body")[0].n_charts  # the shipped body structure
    assert resolved["dataset"]["charts"] == shipped and resolved["chart_size"] == 64
    g = resolved["model_config"]["generator"]
    assert g["widths"] == [1536, 768, 384, 192, 96] and g["landmark_start_epoch"] == 50
    assert resolved["config"]["batch_size"] == 64 and resolved["config"]["epochs"] == 100
    assert not (tmp_path / "r").exists()


def test_overrides_parse_values():
    parsed = parse_overrides(["batch_size=8", "betas=0.5,0.99", "steps=none", "pairs-share-z=true",
                              "normalization=residual", "attributes=weight"])  # fmt: skip
    expected = {"batch_size": 8, "betas": (0.5, 0.99), "steps": None, "pairs_share_z": True}
    assert parsed == {**expected, "normalization": "residual", "attributes": "weight"}
    with pytest.raises(TrainingError, match="KEY=VALUE"):
        parse_overrides(["oops"])


def test_two_gloo_processes_train_together(datasets, tmp_path):
    run = tmp_path / "ddp"
    overrides = shrunk("cpu-body", encoder_steps=1)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "-m", "rank3dgan", *_cli_args(datasets["lite"], run, 2, overrides)]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1")
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    state = read_checkpoint(run / "checkpoint-last.pt")
    assert state["step"] == 2 and len(state["rng"]) == 2
    # Each process drew its own batches (its own RNG stream).
    assert not torch.equal(state["rng"][0]["data"], state["rng"][1]["data"])
    load_checkpoint(run / "checkpoint-last.pt").meshes(torch.zeros(1, 8), 0.0)
    # Both copies' weights are equal after training (averaged gradients, same seed).
    records = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    spread = [r for r in records if "ddp/replica_spread/generator" in r]
    assert len(spread) == 1
    assert spread[0]["ddp/replica_spread/generator"] == 0.0
    assert spread[0]["ddp/replica_spread/critic"] == 0.0


def test_encoder_steps_flag_and_basis_clamp_show_in_the_dry_run(datasets, tmp_path, capsys):
    """`--encoder-steps` sets the encoder phase; cpu-body's basis:64 is clamped to what 36
    training meshes span, and the dry run says so."""
    args = ["train", "--preset", "cpu-body", "--data", str(datasets["lite"]),
            "--out", str(tmp_path / "r"), "--dry-run", "--encoder-steps", "0"]  # fmt: skip
    code = cli_main(args)
    assert code == 0
    resolved = json.loads(capsys.readouterr().out)
    train_meshes = resolved["dataset"]["train_meshes"]
    assert resolved["config"]["encoder_steps"] == 0
    assert resolved["config"]["generator_output"] == f"basis:{train_meshes - 1}"
    assert resolved["model_config"]["generator"]["basis_size"] == train_meshes - 1
    assert any("basis:64" in note for note in resolved["notes"])
