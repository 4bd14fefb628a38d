"""The training configuration (a frozen dataclass) and its checkpoint form (docs/training.md).

It sits in :mod:`rank3dgan.trained`, below the training loop, because a checkpoint stores it and
rebuilds the model from it: generation, evaluation and the viewer read it without importing the
loop. Each field carries a docstring right below it; ``rank3dgan train --help`` lists them. The
number of charts K and of attributes A are not fields: they come from the dataset's structure
and from ``attributes``. The presets and ``--set`` parsing are in
:mod:`rank3dgan.training.config`; :func:`apply_overrides` coerces the values, and
:mod:`rank3dgan.trained.retired` says what a stored configuration may still name of the options
that are gone.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

from rank3dgan.models.config import CriticConfig, GeneratorConfig, ModelConfig, model_config
from rank3dgan.models.latent_start import parse_start
from rank3dgan.trained.errors import TrainingError
from rank3dgan.trained.retired import retire, retire_model_fields

NORMALIZATIONS = ("dataset", "residual")
ADVERSARIAL_LOSSES = ("wgan-gp", "non-saturating")


@dataclass(frozen=True)
class TrainConfig:
    """Everything one training run needs besides the dataset (docs/training.md)."""

    data_source: str = "anny-body"
    """Dataset source the preset is tuned for (`rank3dgan prepare SOURCE`); informational."""
    attributes: tuple[str, ...] | None = None
    """Ranked attributes, in order; None ranks every dataset attribute, () trains an
    unconditional GAN (no rank head loss, no r input)."""
    chart_size: int | None = None
    """n, chart resolution (a power of two); None takes the dataset's chart size."""
    generator_widths: tuple[int, ...] = (1536, 768, 384, 192, 96)
    """G channels at 4x4, 8x8, ..., n x n (log2(n/4) + 1 entries); D and E use them reversed,
    n x n to 4x4, as the paper's networks do."""
    latent_dim: int = 128
    """Dimension of z ~ N(0, I)."""
    generator_output: str = "charts"
    """What G makes: "charts" (the reference's convolutional generator) or "basis:K" (an MLP
    emits K coefficients of a PCA basis of the training meshes, stored in the checkpoint;
    charts = normalise(W (mean + B c)), so the critic, the FCN and mean-FID still see charts,
    and the mesh comes out exactly, without the lift)."""
    mlp_widths: tuple[int, ...] = (256, 256)
    """Hidden widths of the MLPs on basis coefficients: the basis generator's and the
    coefficient critic's."""
    latent_start: str = "none"
    """What a basis G starts as on its leading m = min(latent_dim, K) whitened coefficients, a
    fixed map of z that the MLP's output is added to: "none" (no start, the MLP alone),
    "gaussian" (z itself: the data's mean and covariance there), "marginals" (each coefficient
    through the real data's quantile function: bounded, the data's marginal shapes) or
    "conditional:N" (a Gaussian mixture of N components on the coefficients and the
    attributes' real scores together, drawn from given the real score at quantile
    u = (r + 1) / 2: G starts with the slider, and where the attributes split the data into
    clusters r picks the cluster). See :mod:`rank3dgan.models.latent_start`."""
    calibrate: bool = False
    """Map the user's r in [-1, 1] onto the real data's quantile scale after the GAN phase, so
    that the slider spans the data's range and no further (stored in the checkpoint, applied by
    generate, edit, evaluate and the viewer). r = R puts the median sample at the real training
    meshes' quantile 0.04 + 0.92 (R + 1) / 2 of the attribute, as a linear ranker fitted on the
    training pairs scores it; encode, edit and transfer then read r* from that scorer
    (:mod:`rank3dgan.trained.editing`)."""
    recentre: bool = False
    """After the GAN phase, subtract G's mean offset from the real training meshes' mean from
    every sample it makes, before the slider's calibration and the encoder (basis output
    only). See :mod:`rank3dgan.training.recentre`. The CPU presets' ranked G carries such an
    offset (2.2 mm per vertex on the lite body); re-centring took its mean-FID from 0.0058 to
    0.0035."""
    calibration_codes: int = 1024
    """Codes z per value of G's r when the calibration measures G's median score (41 values of
    r per attribute). Near the slider's ends real scores are sparse, so the median's error is a
    large error in quantile: the ends' mean quantile error is 0.022-0.030 with 64 codes, 0.012-
    0.015 with 256 and 0.004-0.005 with 1024, about 40 s per attribute on one thread for a
    basis-head G (``benchmarks/results/calibration_codes_body_weight_gender.json``). Fewer is
    faster and noisier: a chart-head G decodes every one of them."""
    snapshot_every: int = 0
    """Also keep a copy of the checkpoint every this many GAN steps, as
    ``checkpoint-step-NNNNNNN.pt`` (0: never), to evaluate along the way."""
    base_convs: int = 1
    """3x3 convolutions at 4x4: G's after its linear layer, D's and E's before their 4x4 valid
    convolution."""
    convs_per_block: int = 2
    """G and D: 3x3 convolutions per resolution block."""
    projection: str = "max"
    """Projection layer orbit reduction: "max" (reference) or "mean"."""
    landmark_start_epoch: int | None = 50
    """Epoch from which G's landmark consistency layer is on; None removes it (one-chart
    structures have no shared landmarks and never use it)."""
    normalization: str = "dataset"
    """Chart normalisation: "dataset" (per chart+channel mean and per chart std over the training
    set; charts keep per-mesh offsets and relative scale, meshes come back metric) or
    "residual" (the training set's mean chart, pixel by pixel, and the per chart std of the
    residuals: G makes each mesh's deviation from the average mesh; metric)."""
    residual_std: float = 1.0
    """Std of the normalised charts under "residual" normalisation. Small values (0.1) match
    the scale of G's output at initialisation (~0.06) and keep the distance between real and
    generated charts near the gradient penalty's unit slope (at 1, 24 charts of 32^2 put them
    ~250 apart and the penalty cannot hold the critic near 1-Lipschitz: GP terms of ~1000)."""
    batch_size: int = 64
    """Real and generated singles per step (global, over all processes)."""
    pair_batch_size: int = 32
    """Real ranked pairs per critic step (global); generated pairs are batch_size // 2."""
    pairs_share_z: bool = False
    """Generated pairs share z and differ only in r (reference: independent z)."""
    epochs: int = 100
    """GAN epochs; an epoch is (training meshes // batch_size) steps."""
    steps: int | None = None
    """GAN steps; overrides epochs when given."""
    n_critic: int = 1
    """Critic steps per generator step."""
    adversarial_loss: str = "wgan-gp"
    """The critics' adversarial loss (chart and coefficient critic alike): "wgan-gp" (the
    paper's: Wasserstein with the gradient penalty ``gp_weight``) or "non-saturating" (the
    logistic GAN loss, G minimising softplus(-D(G)), with an R1 penalty ``r1_weight`` / 2
    E||grad D(x)||^2 on the real inputs; Mescheder et al. 2018)."""
    gp_weight: float = 10.0
    """lambda, weight of the WGAN-GP gradient penalty."""
    r1_weight: float = 1.0
    """gamma of the R1 penalty under ``adversarial_loss=non-saturating``."""
    quantile_weight: float = 0.0
    """Weight in L_G of ``mean(((s(G(z, r)) - S((r + 1) / 2)) / sd)^2)``: s is the attribute
    scorer fitted on the training pairs before the GAN (:mod:`rank3dgan.trained.scorer`), S its
    real training scores' quantile function (clipped to the 2nd-98th percentiles) and sd their
    std, so that G's r means the real data's quantile of the attribute whatever z is (r is then
    identifiable for editing, and uniform r gives the data's own spread). 0: off; basis output
    only."""
    coefficient_critic_weight: float = 0.0
    """Weight in L_G of a second, MLP critic on G's basis coefficients
    (:mod:`rank3dgan.models.coefficient_critic`; generator_output basis:K only; 0: off). It
    trains with the critics' loss on the real meshes' coefficients, milliseconds a step, at
    ``lr_critic``; it sees them scaled by the basis stds (normalised to unit RMS), so a
    direction counts as much as it moves the mesh, and its WGAN head also sees the batch's
    feature std (ProGAN's minibatch standard deviation), so a collapsed batch is told from a
    diverse one."""
    coefficient_critic_steps: int = 1
    """Coefficient-critic steps per generator step."""
    coefficient_rank_weight: float = 0.0
    """Weight in L_G of the coefficient critic's rank head on G's pairs (its rank head always
    trains on real pairs); 0 leaves control to the chart critic's rank head."""
    chart_critic_every: int = 1
    """Train the chart critic, and add its terms to L_G, every this many generator steps (the
    coefficient critic works every step); 1 is the paper's loop."""
    least_change_weight: float = 0.0
    """Weight of a least-change penalty mean ||c(z, r1) - c(z, r2)||^2 on G's shared-z pairs
    (basis output: whitened coefficients), so r moves the mesh no more than the ranking needs
    (0: off; needs pairs_share_z). Under a ``conditional`` latent start it charges only the
    move beyond the start's own path (``BasisGenerator.start_path``)."""
    lr_generator: float = 1e-4
    """Adam learning rate of G."""
    lr_critic: float = 1e-4
    """Adam learning rate of D (and of the coefficient critic)."""
    betas: tuple[float, float] = (0.5, 0.9)
    """Adam betas of G, D and E."""
    encoder_steps: int = 5000
    """Encoder steps after the GAN, with ||G(E(x)) - x||^2 on real charts plus
    ||E(G(z, r)) - (z, r)||^2 on generated ones (G frozen; the second anchors r on generated
    meshes, as RankCGAN's encoder)."""
    encoder_lr: float = 1e-4
    """Adam learning rate of E."""
    seed: int = 0
    """Seeds initialisation, batches, z, r and the penalty's interpolation."""
    log_every: int = 10
    """Steps between JSON-lines / TensorBoard records."""
    eval_every: int = 250
    """Steps between held-out rank accuracy and r-sweep measurements."""
    sample_every: int = 1000
    """Steps between sample renders of an r sweep, also rendered at the end (0: never)."""
    checkpoint_every: int = 500
    """Steps between checkpoints (one is always written at the end)."""
    sample_count: int = 4
    """Fixed latent codes in sample renders and sweep measurements."""
    sweep_points: int = 5
    """Values of r from -1 to 1 in a sweep."""

    def __post_init__(self) -> None:
        n = self.chart_size
        if n is not None and (n < 4 or n & (n - 1)):
            raise TrainingError(f"chart_size must be a power of two >= 4 (e.g. 32, 64), got {n}")
        for name, allowed in (("normalization", NORMALIZATIONS),
                              ("adversarial_loss", ADVERSARIAL_LOSSES)):  # fmt: skip
            if getattr(self, name) not in allowed:
                raise TrainingError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.latent_start != "none":
            try:
                parse_start(self.latent_start)
            except ValueError as exc:
                raise TrainingError(str(exc).replace("be gaussian", "be none, gaussian")) from None
        _check_counts(self)
        _check_combinations(self)

    @property
    def basis_size(self) -> int | None:
        """K of ``generator_output == "basis:K"``; None for the chart generator.

        Raises:
            TrainingError: a generator_output that is not "charts" or "basis:K".
        """
        kind, _, size = self.generator_output.partition(":")
        if kind == "charts" and not size:
            return None
        if kind == "basis" and size.isdigit() and int(size) >= 1:
            return int(size)
        raise TrainingError(
            "generator_output must be 'charts' or 'basis:K' with K >= 1 (e.g. basis:64), got "
            f"{self.generator_output!r}"
        )

    @property
    def ranked(self) -> bool:
        """Whether the run learns attribute controls (False for unconditional baselines)."""
        return self.attributes != ()

    def model(self, num_charts: int, chart_size: int, chart_kind: str, num_attributes: int):
        """The ModelConfig of this run for a dataset with K charts of the given kind.

        Raises:
            TrainingError: widths that do not fit the chart size, or another bad combination.
        """
        landmark = self.landmark_start_epoch if num_charts > 1 else None
        skip = self.latent_start != "none"
        try:
            return model_config(
                num_charts,
                chart_size,
                num_attributes,
                tuple(self.generator_widths),
                tuple(reversed(self.generator_widths)),
                latent_dim=self.latent_dim,
                base_convs=self.base_convs,
                convs_per_block=self.convs_per_block,
                top_convs=self.base_convs,
                projection=self.projection,
                landmark_start_epoch=landmark,
                chart_kind=chart_kind,
                output="charts" if self.basis_size is None else "basis",
                basis_size=self.basis_size or 64,
                mlp_widths=tuple(self.mlp_widths),
                latent_skip=skip,
                latent_start=self.latent_start if skip else "gaussian",
            )
        except (ValueError, TypeError) as exc:
            raise TrainingError(f"model configuration: {exc}") from None


def _check_counts(config: TrainConfig) -> None:
    """Counts that must be >= 1 and weights, sizes and cadences that must be >= 0."""
    at_least_one = ("batch_size", "n_critic", "sample_count", "sweep_points", "calibration_codes",
                    "coefficient_critic_steps", "chart_critic_every")  # fmt: skip
    for name in at_least_one:
        if getattr(config, name) < 1:
            raise TrainingError(f"{name} must be >= 1, got {getattr(config, name)}")
    if config.batch_size < 2:
        raise TrainingError("batch_size must be >= 2 (generated pairs need two samples)")
    if not config.residual_std > 0:
        raise TrainingError(f"residual_std must be > 0, got {config.residual_std}")
    for name in ("steps", "epochs", "encoder_steps", "pair_batch_size", "snapshot_every",
                 "quantile_weight", "r1_weight", "coefficient_critic_weight",
                 "coefficient_rank_weight", "least_change_weight"):  # fmt: skip
        value = getattr(config, name)
        if value is not None and value < 0:
            raise TrainingError(f"{name} must be >= 0, got {value}")


def _check_combinations(config: TrainConfig) -> None:
    """Options that need another one (the message says which ``--set`` fixes it)."""
    critic = config.coefficient_critic_weight > 0
    if config.basis_size is None:
        on = {"latent_start": config.latent_start != "none",
              "coefficient_critic_weight": critic,
              "coefficient_rank_weight": config.coefficient_rank_weight > 0,
              "least_change_weight": config.least_change_weight > 0,
              "quantile_weight": config.quantile_weight > 0,
              "recentre": config.recentre,
              "chart_critic_every": config.chart_critic_every > 1}  # fmt: skip
        flags = {"latent_start": "none", "recentre": "false", "chart_critic_every": "1"}
        if any(on.values()):
            fix = " ".join(f"--set {k}={flags.get(k, '0')}" for k, v in on.items() if v)
            raise TrainingError(
                "generator_output=charts has no basis coefficients for "
                f"{', '.join(k for k, v in on.items() if v)}; add {fix} (the preset "
                "cpu-body-charts has them off), or use generator_output=basis:64"
            )
    if config.least_change_weight > 0 and not config.pairs_share_z:
        raise TrainingError("least_change_weight needs pairs_share_z=true")
    if config.coefficient_rank_weight > 0 and not critic:
        raise TrainingError(
            "coefficient_rank_weight needs the coefficient critic (coefficient_critic_weight > 0)"
        )
    if config.chart_critic_every > 1 and not critic:
        raise TrainingError(
            "chart_critic_every > 1 leaves G without a critic on the other steps; set "
            "coefficient_critic_weight > 0 or chart_critic_every=1"
        )


def model_config_from_dict(data: dict[str, Any]) -> ModelConfig:
    """Rebuild a ModelConfig from ``dataclasses.asdict`` output (lists back to tuples).

    Raises:
        TrainingError: a stored model that used a retired option
            (:func:`rank3dgan.trained.retired.retire_model_fields`).
    """

    def fix(d: dict[str, Any]) -> dict[str, Any]:
        kept = retire_model_fields(d)
        return {k: tuple(v) if isinstance(v, list) else v for k, v in kept.items()}

    return ModelConfig(
        GeneratorConfig(**fix(data["generator"])), CriticConfig(**fix(data["critic"]))
    )


def config_to_dict(config: TrainConfig) -> dict[str, Any]:
    """JSON-friendly form of a config (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of :func:`config_to_dict`; a stored config's retired fields are dropped when
    it did not use them, and refused with a TrainingError when it did
    (:mod:`rank3dgan.trained.retired`)."""
    return apply_overrides(TrainConfig(), dict(data))


def apply_overrides(config: TrainConfig, overrides: dict[str, Any] | None) -> TrainConfig:
    """``config`` with some fields replaced, each value coerced to the field's kind.

    Raises:
        TrainingError: an unknown field, a retired option in use, or a value of the wrong kind.
    """
    if not overrides:
        return config
    overrides = retire(config, overrides)
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise TrainingError(
            f"unknown config field(s) {unknown}; known fields: {', '.join(sorted(fields))}"
        )
    values = {}
    for key, value in overrides.items():
        default = getattr(TrainConfig(), key)
        kind = type(getattr(config, key)) if getattr(config, key) is not None else type(default)
        if isinstance(value, list):
            value = tuple(value)
        if key == "attributes" and isinstance(value, str):
            value = (value,) if value else ()
        if value is not None and kind is tuple and not isinstance(value, tuple):
            value = (value,)
        if isinstance(value, int) and not isinstance(value, bool) and kind is float:
            value = float(value)
        ok = (
            value is None
            or kind is type(None)
            or isinstance(value, kind)
            or (kind is int and isinstance(value, int) and not isinstance(value, bool))
        )
        if not ok:
            got = f"{value!r} ({type(value).__name__})"
            raise TrainingError(f"config field {key} expects {kind.__name__}, got {got}")
        values[key] = value
    return dataclasses.replace(config, **values)


def describe_fields() -> str:
    """One line per field with its default and docstring (for ``--help``)."""
    import inspect

    source = inspect.getsource(TrainConfig)
    lines = []
    for field in dataclasses.fields(TrainConfig):
        marker = f"    {field.name}:"
        doc = ""
        if marker in source:
            rest = source.split(marker, 1)[1]
            if '"""' in rest:
                doc = rest.split('"""', 2)[1].split(".")[0].replace("\n", " ")
                doc = " ".join(doc.split())
        lines.append(f"  {field.name}: {doc}")
    return "\n".join(lines)
