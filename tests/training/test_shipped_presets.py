"""Every shipped model is remade by its preset: the configuration stored in models/NAME.pt is
the ``NAME`` preset's, apart from the seed (a run's own choice)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from rank3dgan.training.config import SHIPPED_PRESETS, config_from_dict, config_to_dict

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_every_shipped_model_has_a_preset():
    assert sorted(SHIPPED_PRESETS) == sorted(p.stem for p in MODELS.glob("*.pt"))


@pytest.mark.parametrize("name", sorted(SHIPPED_PRESETS))
def test_the_stored_configuration_is_the_preset(name):
    state = torch.load(MODELS / f"{name}.pt", map_location="cpu", weights_only=False)
    stored = config_from_dict(state["config"])
    preset = dataclasses.replace(SHIPPED_PRESETS[name], seed=stored.seed)
    assert config_to_dict(stored) == config_to_dict(preset)
    assert int(state["step"]) == preset.steps
