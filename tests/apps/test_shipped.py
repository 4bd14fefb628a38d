"""The shipped models (models/*.pt): every command works on them and a larger r ranks higher
under the model's own ranker. Skipped until the models are trained. RANK3DGAN_MODELS=DIR points
them at candidate models elsewhere."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from rank3dgan.apps.edit import edit, transfer
from rank3dgan.apps.generate import generate
from rank3dgan.apps.latents import load_model

MODELS = Path(os.environ.get("RANK3DGAN_MODELS", Path(__file__).resolve().parents[2] / "models"))
SHIPPED = [("body-weight-cpu.pt", "weight"), ("face-happy-cpu.pt", "happy")]


def _shipped(name: str) -> Path:
    path = MODELS / name
    if not path.is_file():
        pytest.skip("shipped model not trained yet")
    return path


@pytest.mark.parametrize(("name", "attribute"), SHIPPED)
def test_shipped_model_generates_and_larger_r_ranks_higher(name, attribute, tmp_path):
    path = _shipped(name)
    count, steps = 4, 5
    result = generate(
        path, tmp_path / "sweep", attributes=(attribute,), steps=steps, count=count, size=64
    )
    assert len(result.files) == count * steps and result.grid.is_file()
    verts = result.verts  # (count * steps, V, 3), z-major
    assert np.isfinite(verts).all()
    loaded = load_model(path)
    column = loaded.attribute_index(attribute)
    scores = loaded.model.rank(torch.from_numpy(verts))[:, column].reshape(count, steps).numpy()
    assert (scores[:, -1] > scores[:, 0]).all(), scores  # r = 1 above r = -1 for every z
    assert (np.diff(scores.mean(axis=0)) > 0).all(), scores  # and monotone on average


@pytest.mark.parametrize(("name", "attribute"), SHIPPED)
def test_shipped_model_edits_and_transfers(name, attribute, tmp_path):
    path = _shipped(name)
    pair = generate(path, tmp_path / "pair", attributes=(attribute,), steps=2, size=32)
    low, high = pair.files
    edited = edit(path, low, tmp_path / "edit", attribute=attribute, steps=3, size=64)
    assert np.isfinite(edited.verts).all() and edited.grid.is_file()
    moved = transfer(path, high, low, tmp_path / "moved.obj", attribute=attribute)
    assert np.isfinite(moved.verts).all() and moved.out.is_file()
    assert moved.info["r_applied"] == pytest.approx(np.clip(moved.info["r_reference"], -1, 1))
    if moved.info["r_applied"] > moved.info["r_target"] + 0.2:
        # The target took a clearly larger value: the ranker puts it above the target's
        # reconstruction G(z_target, r_target) (edit's first mesh).
        loaded = load_model(path)
        column = loaded.attribute_index(attribute)
        both = torch.from_numpy(np.stack([edited.verts[0], moved.verts[0]]))
        scores = loaded.model.rank(both)[:, column]
        assert scores[1] > scores[0], scores
