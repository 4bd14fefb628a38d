"""Training presets (docs/training.md) and ``--set KEY=VALUE`` parsing.

The configuration dataclass itself, with its checkpoint form, is in :mod:`rank3dgan.trained.config`
(re-exported here); ``--set KEY=VALUE`` overrides any field (:func:`apply_overrides`).
"""

from __future__ import annotations

import ast
import dataclasses
import json
from typing import Any

from rank3dgan.trained.config import (
    NORMALIZATIONS,
    TrainConfig,
    TrainingError,
    apply_overrides,
    config_from_dict,
    config_to_dict,
    describe_fields,
    model_config_from_dict,
)

__all__ = [
    "COEFFICIENT_OPTIONS_OFF",
    "NORMALIZATIONS",
    "TRAIN_PRESETS",
    "TrainConfig",
    "TrainingError",
    "apply_overrides",
    "config_from_dict",
    "config_to_dict",
    "describe_fields",
    "get_preset",
    "model_config_from_dict",
    "parse_overrides",
    "parse_value",
]

_BODY_CPU = dict(
    data_source="anny-body-lite",
    attributes=("weight",),
    chart_size=32,
    generator_widths=(256, 128, 64, 32),
    base_convs=0,
    convs_per_block=1,
    projection="mean",
    landmark_start_epoch=None,
    # Residual normalisation at std 0.03 (measured, lite3000, 400 steps): gradient-penalty
    # terms 0.4-2.6 instead of 25-800 with per-mesh or unit-std statistics; held-out rank
    # accuracy 0.997; mean-FID 0.30 (per-mesh: 0.79 after 2,000 steps); and generated meshes
    # come back metric (pipeline round trip 5.4 mm; per-mesh statistics: 113 mm).
    normalization="residual",
    residual_std=0.03,
    batch_size=32,
    pair_batch_size=16,
    pairs_share_z=True,
    lr_generator=2e-4,
    lr_critic=2e-4,
    # The slider ablation (benchmarks/results/control.md): G emits 64 coefficients
    # of the training meshes' PCA basis instead of pixels. At the same steps and seed it is
    # the only recipe that met the slider targets: meshes stay in the data's span (nearest
    # real ~1x held-out) and r moves volume by ~2 SD with little height leakage; the pixel
    # head drifts away from the data while its rank loss grows. The calibration maps the
    # slider onto the real score range.
    generator_output="basis:64",
    # The diversity ablation (benchmarks/results/diversity.md): the chart critic
    # alone drops modes (COV 0.40, 1-NNA 0.78 on 300 random samples). G now starts as a fixed
    # map of z on the whitened coefficients (a latent start); a cheap MLP critic on the metric
    # coefficients, with minibatch std, takes 5 steps per generator step, and its rank head
    # orders G's pairs; the chart critic (the paper's) trains every 4th step; a least-change
    # penalty keeps r from moving the mesh more than the ranking needs. At step 600 of the
    # same seed: COV 0.54, 1-NNA 0.58, volume +1.0 SD, height leakage 0.07.
    # benchmarks/results/diversity.md: G starts at each whitened coefficient's own
    # real distribution instead of the Gaussian, whose tails leave anny's bounded phenotypes.
    # lite3000, 1,200 steps, same seed: random samples 1.76x -> 1.41x from real, COV / 1-NNA
    # 0.51 / 0.59 -> 0.59 / 0.55, held-out rank accuracy 0.85 -> 1.00. Where the attributes
    # split the data into clusters (raised arms; the face's age, gender and fat, each
    # two-humped) G then cannot carry r across them: train those with
    # --set latent_start=conditional:10, which starts G at the data's mixture given the score
    # r asks for (the arms-raised-cpu and face-age-gender-cpu presets; models/README.md).
    latent_start="marginals",
    coefficient_critic_weight=1.0,
    coefficient_critic_steps=5,
    coefficient_rank_weight=1.0,
    chart_critic_every=4,
    least_change_weight=0.05,
    # The editing ablation (benchmarks/results/editing.md): a loss that puts the scorer's score of
    # G(z, r) at the real quantile (r + 1) / 2 makes r mean the attribute whatever z is. At
    # step 600 of lite3000: transfer carries 99% of the weight difference (95-103%), edit --to
    # lands 0.02 from its quantile, r* Spearman 0.993; COV 0.56, 1-NNA 0.57, volume +1.58 SD,
    # height leakage 0.02 (without it, the shipped model: 81%, 0.075, 0.856 via E).
    quantile_weight=1.0,
    # benchmarks/results/mean_fid_draws_body_weight.json:
    # the ranked G's samples share an offset from the real mean (2.2 mm per vertex on the
    # lite body) that mean-FID sees; re-centring after the GAN (training.recentre) took
    # body-weight-cpu's mean-FID from 0.0058 to 0.0035 (unconditional 0.0021).
    recentre=True,
    calibrate=True,
    steps=1200,
    encoder_steps=500,
    eval_every=200,
    sample_every=400,
    checkpoint_every=200,
)
COEFFICIENT_OPTIONS_OFF = dict(
    latent_start="none",
    quantile_weight=0.0,
    coefficient_critic_weight=0.0,
    coefficient_rank_weight=0.0,
    least_change_weight=0.0,
    recentre=False,
    chart_critic_every=1,
)
"""The basis-coefficient options of the CPU presets, switched off: what a CPU preset needs
besides ``generator_output=charts`` to run the paper's convolutional chart head."""
_FACE_CPU = dict(
    _BODY_CPU,
    data_source="anny-face",
    attributes=("happy",),
    chart_size=64,
    generator_widths=(128, 64, 32, 16, 8),
    # The face's one-chart critic is cheap, and trained every 4th step its rank head reached
    # only 0.68 held-out accuracy in 1,200 steps (width leakage 0.24); every step: 1.00, width
    # leakage 0.14 (benchmarks/results/diversity.md, face rows).
    chart_critic_every=1,
)

TRAIN_PRESETS: dict[str, TrainConfig] = {
    # The paper's human model on anny-body: the 26 charts of the shipped
    # structure at 64^2, batch 64 (32 pairs), 100 epochs, landmark layer from epoch 50.
    "paper-body64": TrainConfig(data_source="anny-body", chart_size=64, sample_every=2000),
    # Reference face model: one disk chart at 128^2, 800 epochs, no landmark layer.
    "paper-face128": TrainConfig(
        data_source="anny-face",
        chart_size=128,
        generator_widths=(1536, 768, 384, 192, 96, 48),
        epochs=800,
        landmark_start_epoch=None,
        sample_every=2000,
    ),
    # 2 CPU cores, <= 45 min: lite body, 24 charts at 32^2, one conv
    # per block, orbit mean, residual normalisation, 32 singles + 16 pairs, Adam 2e-4,
    # shared-z generated pairs.
    "cpu-body": TrainConfig(**_BODY_CPU),
    # The same idea for faces: one expression (happy), one disk chart at 64^2 (1,789 vertices
    # need more than 32^2 pixels), half the body's widths: about 1/4 of its FLOPs per step.
    "cpu-face": TrainConfig(**_FACE_CPU),
}
# The paper's convolutional chart head on the CPU body preset (the pixel head of the
# slider ablation; the coefficient critic needs basis coefficients, so it is off).
TRAIN_PRESETS["cpu-body-charts"] = TrainConfig(
    **{**_BODY_CPU, **COEFFICIENT_OPTIONS_OFF, "generator_output": "charts"}
)
for _name in ("paper-body64", "paper-face128", "cpu-body", "cpu-face"):
    # Unconditional baselines: the same model without ranking.
    TRAIN_PRESETS[f"{_name}-uncond"] = dataclasses.replace(TRAIN_PRESETS[_name], attributes=())
"""Named training configurations (``rank3dgan train --preset NAME``)."""

_SHIPPED_LOGGING = dict(snapshot_every=300, eval_every=300, sample_every=600)
SHIPPED_PRESETS: dict[str, TrainConfig] = {
    # One per file in models/, named after it: its card's recipe is `rank3dgan prepare ...`
    # then `rank3dgan train --preset NAME`, and tests/training/test_shipped_presets.py checks
    # that each file's stored configuration is its preset's (apart from the seed).
    # 150 encoder steps, not 500: a basis G's editing needs no more (r* Spearman, transfer,
    # edit --to and the round trip as at 500 steps; benchmarks/results/speed.md).
    "body-weight-cpu": dataclasses.replace(
        TRAIN_PRESETS["cpu-body"],
        steps=600,
        encoder_steps=150,
        adversarial_loss="non-saturating",
        **_SHIPPED_LOGGING,
    ),
    # Trained on faces whose smile is spread over the whole range (`--spread range`), with
    # the conditional start: sweep ends inside the real range, random samples 1.13x from
    # real (the marginal start on the same data: low end below p2, 1.37x; models/README.md).
    "face-happy-cpu": dataclasses.replace(
        TRAIN_PRESETS["cpu-face"],
        steps=600,
        adversarial_loss="non-saturating",
        calibration_codes=64,
        latent_start="conditional:20",
        **_SHIPPED_LOGGING,
    ),
    "arms-raised-cpu": dataclasses.replace(
        TRAIN_PRESETS["cpu-body"], attributes=("raised_arms",), latent_start="conditional:10"
    ),
    "body-weight-gender-cpu": dataclasses.replace(
        TRAIN_PRESETS["cpu-body"],
        attributes=("weight", "gender"),
        recentre=False,
        **_SHIPPED_LOGGING,
    ),  # fmt: skip
    "face-age-gender-cpu": dataclasses.replace(
        TRAIN_PRESETS["cpu-face"],
        attributes=("age", "gender", "fat"),
        latent_start="conditional:20",
        steps=600,
        snapshot_every=300,
    ),
    # The paper's six face expressions, all ranked by one critic, on faces whose six
    # intensities are drawn independently over the whole range (`--spread range`): the face
    # identity recipe, whose conditional start carries r across the data's clusters.
    "face-expressions-cpu": dataclasses.replace(
        TRAIN_PRESETS["cpu-face"],
        attributes=("anger", "disgust", "fear", "happy", "sad", "surprise"),
        latent_start="conditional:20",
        steps=600,
        snapshot_every=300,
    ),
}
TRAIN_PRESETS.update(SHIPPED_PRESETS)


def get_preset(name: str) -> TrainConfig:
    """The preset called ``name``.

    Raises:
        TrainingError: unknown name (the message lists the known ones).
    """
    if name not in TRAIN_PRESETS:
        raise TrainingError(
            f"unknown preset {name!r}; choose one of {', '.join(sorted(TRAIN_PRESETS))}"
        )
    return TRAIN_PRESETS[name]


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON or a Python literal when it parses, else the string itself.

    ``none``/``null`` give None; ``true``/``false`` give booleans; ``64,32`` gives a tuple.
    """
    lowered = text.strip().lower()
    if lowered in ("none", "null"):
        return None
    if lowered in ("true", "false"):
        return lowered == "true"
    for parse in (json.loads, ast.literal_eval):
        try:
            return parse(text)
        except (ValueError, SyntaxError):
            pass
    if "," in text:
        return tuple(parse_value(part) for part in text.split(",") if part.strip())
    return text


def parse_overrides(items: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``["KEY=VALUE", ...]`` -> ``{KEY: value}``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise TrainingError(f"--set expects KEY=VALUE, got {item!r}")
        out[key.strip().replace("-", "_")] = parse_value(value)
    return out
