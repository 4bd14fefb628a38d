"""A checkpoint is read once per load, whatever its format: `open_checkpoint` reads the bytes,
hashes them when asked and `torch.load`s them, and every loader takes what it read."""

from __future__ import annotations

import builtins
import hashlib
import io
from pathlib import Path

import pytest
import torch


@pytest.fixture(scope="module")
def baseline_checkpoint(tiny_run, tmp_path_factory):
    from rank3dgan.baselines import train_baseline

    return train_baseline("linear", tiny_run / "data", tmp_path_factory.mktemp("linear") / "run")


@pytest.fixture()
def opens(monkeypatch):
    """``opens(path)``: how many times ``path`` was opened since the test began (through
    ``open``, ``io.open`` or ``Path.open``/``Path.read_bytes``, which call ``io.open``)."""
    seen: list[Path] = []
    real = builtins.open

    def counting(file, *args, **kwargs):
        if isinstance(file, (str, Path)):
            seen.append(Path(file).resolve())
        return real(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counting)
    monkeypatch.setattr(io, "open", counting)
    return lambda path: seen.count(Path(path).resolve())


def test_a_rank3dgan_checkpoint_is_read_once(tiny_run, opens):
    from rank3dgan.baselines import load_system
    from rank3dgan.trained import TrainedModel

    path = tiny_run / "run" / "checkpoint-last.pt"
    model = load_system(path)
    assert isinstance(model, TrainedModel)
    assert opens(path) == 1


def test_a_baseline_checkpoint_is_read_once(baseline_checkpoint, opens):
    from rank3dgan.baselines import BaselineModel, load_system

    model = load_system(baseline_checkpoint.parent)  # a run directory works too
    assert isinstance(model, BaselineModel) and model.kind == "linear"
    assert opens(baseline_checkpoint) == 1


@pytest.mark.parametrize("which", ["rank3dgan", "baseline"])
def test_the_applications_hash_the_bytes_they_load(which, tiny_run, baseline_checkpoint, opens):
    from rank3dgan.apps import latents

    path = tiny_run / "run" / "checkpoint-last.pt" if which == "rank3dgan" else baseline_checkpoint
    latents._CACHE.clear()
    loaded = latents.load_model(path)
    assert opens(path) == 1
    assert loaded.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert loaded.path == path


def test_loaders_take_what_was_read(tiny_run, baseline_checkpoint, opens):
    from rank3dgan.baselines import load_baseline
    from rank3dgan.trained.checkpoint import open_checkpoint, read_checkpoint
    from rank3dgan.trained.model import load_checkpoint

    ours = open_checkpoint(tiny_run / "run")
    theirs = open_checkpoint(baseline_checkpoint)
    assert ours.format == "rank3dgan-checkpoint" and theirs.format == "rank3dgan-baseline"
    assert ours.sha256 is None  # hashed only when asked
    read_checkpoint(ours), load_checkpoint(ours), load_baseline(theirs)
    assert opens(ours.path) == opens(theirs.path) == 1


def test_each_loader_refuses_the_other_format(tiny_run, baseline_checkpoint):
    from rank3dgan.baselines import BaselineError, is_baseline, load_baseline
    from rank3dgan.trained import TrainingError, load_checkpoint

    with pytest.raises(TrainingError, match="not a rank3dgan-checkpoint file"):
        load_checkpoint(baseline_checkpoint)
    with pytest.raises(BaselineError, match="not a rank3dgan baseline checkpoint"):
        load_baseline(tiny_run / "run")
    assert is_baseline(baseline_checkpoint) and not is_baseline(tiny_run / "run")


def test_missing_and_foreign_files_name_the_file(tmp_path):
    from rank3dgan.baselines import BaselineError, is_baseline, load_baseline, load_system
    from rank3dgan.trained import TrainingError

    missing = tmp_path / "missing.pt"
    with pytest.raises(TrainingError, match="missing.pt: no checkpoint there"):
        load_system(missing)
    with pytest.raises(BaselineError, match="missing.pt: no checkpoint there"):
        load_baseline(missing)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(TrainingError, match="garbage.pt: unreadable checkpoint"):
        load_system(garbage)
    listed = tmp_path / "list.pt"
    torch.save([1, 2], listed)
    with pytest.raises(TrainingError, match="list.pt: not a rank3dgan-checkpoint file"):
        load_system(listed)
    assert not is_baseline(missing) and not is_baseline(garbage) and not is_baseline(listed)
