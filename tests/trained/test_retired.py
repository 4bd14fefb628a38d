"""Retired options: a stored (or ``--set``) value that leaves one off is dropped, and one that
used it is refused with an error that names it (src/rank3dgan/trained/retired.py)."""

from __future__ import annotations

import dataclasses

import pytest

from rank3dgan.trained.config import (
    TrainingError,
    config_from_dict,
    config_to_dict,
    model_config_from_dict,
)
from rank3dgan.trained.retired import RETIRED, RETIRED_MODEL
from rank3dgan.training.config import get_preset

OFF = {
    # What a checkpoint written before the retirement stores when it did not use them.
    "decoder_basis_size": 64, "decoder_widths": [256, 256], "decoder_steps": 3000,
    "coefficient_critic_input": "metric", "rank_ramp_steps": 0, "rank_gp_weight": 0.0,
    "global_scale": False, "calibration_scale": "quantile",
    "critic_widths": [32, 64, 128, 256], "top_convs": 0, "coefficient_critic_lr": 2e-4,
    "coefficient_critic_widths": [256, 256], "minibatch_std": True, "rank_weight": 1.0,
    "ema_decay": 0.999, "landmark_gamma": 10.0, "encoder_latent_weight": 1.0,
    "latent_skip": True,
}  # fmt: skip

USED = [
    ("generator_output", "decoder:8"),
    ("normalization", "per-mesh"),
    ("latent_start", "mixture:10"),
    ("latent_start", "conditional"),
    ("coefficient_critic_input", "code"),
    ("coefficient_critic_input", "whitened"),
    ("rank_ramp_steps", 300),
    ("rank_gp_weight", 1.0),
    ("global_scale", True),
    ("calibration_scale", "score"),
    ("critic_widths", [8, 8, 8, 8]),
    ("top_convs", 1),
    ("coefficient_critic_lr", 1e-3),
    ("coefficient_critic_widths", [64]),
    ("minibatch_std", False),
    ("rank_weight", 0.5),
    ("ema_decay", 0.99),
    ("landmark_gamma", 1.0),
    ("encoder_latent_weight", 0.0),
]


def test_every_retired_field_is_covered_here():
    assert set(OFF) == {*RETIRED, "latent_skip"}
    assert {k for k, _ in USED} >= set(RETIRED) - {"decoder_basis_size", "decoder_widths",
                                                   "decoder_steps"}  # fmt: skip


def test_a_stored_config_that_left_them_off_loads_as_its_preset():
    preset = get_preset("cpu-body")
    stored = {**config_to_dict(preset), **OFF}
    assert config_from_dict(stored) == preset
    # The paper's presets stored the old defaults: no skip, whitened, no minibatch std,
    # calibration off; the coefficient critic was off, so none of them was read.
    paper = get_preset("paper-body64")
    old = {**config_to_dict(paper), "latent_skip": False, "latent_start": "gaussian",
           "coefficient_critic_input": "whitened", "minibatch_std": False,
           "coefficient_critic_lr": 2e-4, "calibration_scale": "score",
           "critic_widths": [96, 192, 384, 768, 1536], "top_convs": 1}  # fmt: skip
    assert config_from_dict(old) == paper
    # A start named with the skip off was never used.
    assert config_from_dict({"latent_skip": False, "latent_start": "mixture:10"}).latent_start == (
        "none"
    )


@pytest.mark.parametrize("key, value", USED)
def test_a_config_that_used_one_is_refused_naming_it(key, value):
    stored = {**config_to_dict(get_preset("cpu-body")), **OFF, key: value}
    with pytest.raises(TrainingError, match=f"{key}=.*retired option"):
        config_from_dict(stored)


def test_latent_skip_without_a_start_is_refused():
    with pytest.raises(TrainingError, match="latent_skip is retired"):
        config_from_dict({"generator_output": "basis:8", "latent_skip": True})


def test_a_stored_model_config_drops_retired_fields_that_are_off():
    cfg = get_preset("cpu-body").model(24, 32, "sphere", 1)
    data = dataclasses.asdict(cfg)
    old = {
        "generator": {**data["generator"], "global_scale": False, "zero_mean": False,
                      "code_size": 0, "decoder_widths": [256, 256]},
        "critic": {**data["critic"], "global_scale": False},
    }  # fmt: skip
    assert model_config_from_dict(old) == cfg
    used = [("generator", "global_scale", True), ("generator", "zero_mean", True),
            ("generator", "code_size", 8), ("critic", "global_scale", True)]  # fmt: skip
    for part, key, value in used:
        assert key in RETIRED_MODEL
        bad = {**old, part: {**old[part], key: value}}
        with pytest.raises(TrainingError, match=f"{key}=.*retired option"):
            model_config_from_dict(bad)
