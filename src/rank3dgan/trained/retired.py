"""The options that are gone, and what a stored configuration may still say of them.

The ablations in docs/results.md found these options no help, and no preset or shipped model
used them, so they were retired; other fields always held what another field implies, or one
value, and went with them. A checkpoint (or ``--set``) may still name them: a value that leaves
the option off, or that the run never read, is dropped; one that used the option is refused,
naming it. :func:`rank3dgan.trained.config.apply_overrides` and
:func:`rank3dgan.trained.config.model_config_from_dict` apply these tables.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rank3dgan.trained.errors import TrainingError


def _no_critic(get: Callable[[str], Any]) -> bool:
    return get("coefficient_critic_weight") <= 0


RETIRED: dict[str, tuple[Callable[[Any, Callable[[str], Any]], bool], str]] = {
    # Options the ablations found no help (docs/results.md): a stored value that leaves the
    # option off, or that it never read, is dropped; one that used it is refused.
    "decoder_basis_size": (lambda v, get: True, "generator_output=decoder:D's basis"),
    "decoder_widths": (lambda v, get: True, "generator_output=decoder:D's widths"),
    "decoder_steps": (lambda v, get: True, "generator_output=decoder:D's fit"),
    "coefficient_critic_input": (
        lambda v, get: v == "metric" or _no_critic(get),
        "the coefficient critic reads metric coefficients; whitened and code are retired",
    ),
    "rank_ramp_steps": (lambda v, get: v == 0, "a schedule for the attribute terms"),
    "rank_gp_weight": (lambda v, get: v == 0, "a gradient penalty on the rank scores"),
    "global_scale": (lambda v, get: v is False, "per-chart log-scales (per-mesh only)"),
    "calibration_scale": (
        lambda v, get: v == "quantile" or not get("calibrate"),
        "the slider is calibrated on the quantile scale; score is retired",
    ),
    # Fields every preset and shipped model set to what another field implies, or never
    # changed: one value is left, so a stored one must be that value.
    "critic_widths": (
        lambda v, get: tuple(v) == tuple(reversed(get("generator_widths"))),
        "D's widths are generator_widths reversed",
    ),
    "top_convs": (lambda v, get: v == get("base_convs"), "D's convolutions at 4x4 are base_convs"),
    "coefficient_critic_lr": (
        lambda v, get: v == get("lr_critic") or _no_critic(get),
        "the coefficient critic learns at lr_critic",
    ),
    "coefficient_critic_widths": (
        lambda v, get: tuple(v) == tuple(get("mlp_widths")) or _no_critic(get),
        "the coefficient critic's widths are mlp_widths",
    ),
    "minibatch_std": (
        lambda v, get: v is True or _no_critic(get),
        "the coefficient critic always has minibatch std",
    ),
    "rank_weight": (lambda v, get: v == 1.0, "nu, the generated pairs' rank loss weight, is 1"),
    "ema_decay": (lambda v, get: v == 0.999, "G's moving average decays at 0.999"),
    "landmark_gamma": (lambda v, get: v == 10.0, "the landmark layer's prior weight is 10"),
    "encoder_latent_weight": (lambda v, get: v == 1.0, "E's latent term weighs 1"),
}
"""Retired field -> (whether a stored or ``--set`` value may be dropped, given the value and the
resulting settings; what the field became). ``latent_skip`` is retired too: false is
``latent_start=none``."""

RETIRED_VALUES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "generator_output": (lambda v: str(v).startswith("decoder"), "decoder:D"),
    "normalization": (lambda v: v == "per-mesh", "per-mesh"),
    "latent_start": (
        lambda v: str(v).startswith("mixture") or v == "conditional",
        "mixture:N and conditional without N",
    ),  # fmt: skip
}
"""Values of kept fields that are retired -> what the message calls them."""


RETIRED_MODEL: dict[str, tuple[Any, ...] | None] = {
    "global_scale": (False,),
    "zero_mean": (False,),
    "code_size": (0,),
    "decoder_widths": None,
}
"""Retired GeneratorConfig / CriticConfig fields -> the values a stored model may have (the
option off; None: any, as the decoder's widths without a decoder)."""


def retire(config: Any, overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` of ``config`` (a TrainConfig) without the retired fields it may drop
    (:data:`RETIRED`).

    Raises:
        TrainingError: a retired option that the overrides (or a stored config) actually use.
    """
    values = dict(overrides)
    if "latent_skip" in values:
        if not values.pop("latent_skip"):
            values["latent_start"] = "none"
        elif values.get("latent_start", config.latent_start) == "none":
            raise TrainingError(
                "latent_skip is retired: latent_start names G's start (none for none); set "
                "latent_start=gaussian (or marginals, conditional:N)"
            )

    def get(name: str) -> Any:
        return values[name] if name in values else getattr(config, name)

    for key, (retired, name) in RETIRED_VALUES.items():
        if key in values and retired(values[key]):
            raise TrainingError(_refusal(f"{key}={values[key]}", name))
    for key in [k for k in values if k in RETIRED]:
        accepts, what = RETIRED[key]
        if not accepts(values[key], get):
            raise TrainingError(_refusal(f"{key}={values[key]!r}", what))
        del values[key]
    return values


def retire_model_fields(fields: dict[str, Any]) -> dict[str, Any]:
    """A stored GeneratorConfig or CriticConfig dict without its retired fields.

    Raises:
        TrainingError: a stored model that used a retired option (:data:`RETIRED_MODEL`).
    """
    out = {}
    for key, value in fields.items():
        if key not in RETIRED_MODEL:
            out[key] = value
        elif RETIRED_MODEL[key] is not None and value not in RETIRED_MODEL[key]:
            raise TrainingError(_refusal(f"the stored model's {key}={value!r}", key))
    return out


def _refusal(setting: str, what: str) -> str:
    return (
        f"{setting} uses a retired option ({what}; docs/results.md says what it did): this "
        "version can neither train nor load it"
    )
