"""The training configuration (a frozen dataclass) and its checkpoint form (docs/training.md).

It sits in :mod:`rank3dgan.trained`, below the training loop, because a checkpoint stores it and
rebuilds the model from it: generation, evaluation and the viewer read it without importing the
loop. Each field carries a docstring right below it; ``rank3dgan train --help`` lists them. The
number of charts K and of attributes A are not fields: they come from the dataset's structure
and from ``attributes``. The presets and ``--set`` parsing are in
:mod:`rank3dgan.training.config`; :func:`apply_overrides` coerces the values.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

from rank3dgan.models.config import CriticConfig, GeneratorConfig, ModelConfig, model_config
from rank3dgan.models.latent_start import parse_start


class TrainingError(ValueError):
    """A training request that cannot run as given; the message names the fix."""


NORMALIZATIONS = ("dataset", "residual", "per-mesh")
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
    """G channels at 4x4, 8x8, ..., n x n (log2(n/4) + 1 entries)."""
    critic_widths: tuple[int, ...] = (96, 192, 384, 768, 1536)
    """D (and E) channels at n x n, ..., 4x4."""
    latent_dim: int = 128
    """Dimension of z ~ N(0, I)."""
    generator_output: str = "charts"
    """What G makes: "charts" (the reference's convolutional generator), "basis:K" (an MLP
    emits K coefficients of a PCA basis of the training meshes, stored in the checkpoint;
    charts = normalise(W (mean + B c)), so the critic, the FCN and mean-FID still see charts,
    and the mesh comes out exactly, without the lift) or "decoder:D" (the MLP emits a D-number
    code; a decoder trained on the real meshes' coefficients before the GAN, then frozen, maps
    it onto the curved sheet the data lie on, in a basis of ``decoder_basis_size``
    directions: :mod:`rank3dgan.models.autoencoder`)."""
    decoder_basis_size: int = 64
    """K, basis directions under generator_output decoder:D."""
    decoder_widths: tuple[int, ...] = (256, 256)
    """Hidden widths of the decoder and its encoder (generator_output decoder:D)."""
    decoder_steps: int = 3000
    """Adam steps that train the autoencoder before the GAN (generator_output decoder:D;
    about 20 s on one thread for the lite body)."""
    mlp_widths: tuple[int, ...] = (256, 256)
    """Hidden widths of the basis generator's MLP (generator_output basis:K)."""
    latent_skip: bool = False
    """Basis generator: coefficients = z[:m] + MLP(z, r) with m = min(latent_dim, K), so G
    starts as the Gaussian on the leading whitened coefficients (the data's mean and
    covariance there) and the GAN learns the rest."""
    latent_start: str = "gaussian"
    """With ``latent_skip``, what G starts as (the fixed map of z the MLP's output is added
    to; :mod:`rank3dgan.models.latent_start`): "gaussian" (z itself: the data's mean and
    covariance), "marginals" (each coefficient through the real data's quantile function:
    bounded, the data's marginal shapes), "conditional" (the real coefficients' line on the
    attributes' real scores, read at the real score of quantile u = (r + 1) / 2, plus the
    residuals' marginals: G starts with the slider), "conditional:N" (a Gaussian mixture of
    N components on the coefficients and the scores together, drawn from given the scores at
    u: where the attributes split the data into clusters, r picks the cluster) or
    "mixture:N" (a Gaussian mixture of N components fitted to the real coefficients; z[:, m]
    picks the component). Without latent_skip there is no start, and this field is not
    used."""
    calibrate: bool = False
    """Map the user's r in [-1, 1] onto the range of r where the median rank score of G(z, r)
    lies between the real training meshes' 2nd and 98th percentile scores (fitted after the
    GAN phase, stored in the checkpoint, applied by generate, edit, evaluate and the viewer),
    so that the slider spans the data's range and no further."""
    recentre: bool = False
    """After the GAN phase, subtract G's mean offset from the real training meshes' mean from
    every sample it makes, before the slider's calibration and the encoder (basis or decoder
    output only). See :mod:`rank3dgan.training.recentre`. The CPU presets' ranked G carries such
    an offset (2.2 mm per vertex on the lite body); re-centring took its mean-FID from 0.0058
    to 0.0035."""
    calibration_scale: str = "quantile"
    """What the calibrated slider means: "quantile" (r = R puts the median sample at the real
    training meshes' quantile 0.04 + 0.92 (R + 1) / 2 of the attribute, as a linear ranker
    fitted on the training pairs scores it; encode, edit and transfer then read r* from that
    scorer: :mod:`rank3dgan.trained.editing`) or "score"
    (a linear map onto where the critic's median rank score spans the real 2nd-98th
    percentiles)."""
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
    """G: 3x3 convolutions at 4x4 after the linear layer."""
    convs_per_block: int = 2
    """G and D: 3x3 convolutions per resolution block."""
    top_convs: int = 1
    """D: 3x3 convolutions at 4x4 before the 4x4 valid convolution."""
    projection: str = "max"
    """Projection layer orbit reduction: "max" (reference) or "mean"."""
    landmark_start_epoch: int | None = 50
    """Epoch from which G's landmark consistency layer is on; None removes it (one-chart
    structures have no shared landmarks and never use it)."""
    landmark_gamma: float = 10.0
    """Weight of the landmark layer's scale prior."""
    normalization: str = "dataset"
    """Chart normalisation: "dataset" (per chart+channel mean and per chart std over the training
    set; charts keep per-mesh offsets and relative scale, meshes come back metric, G has no
    zero-mean layer), "residual" (the training set's mean chart, pixel by pixel, and the per
    chart std of the residuals: G makes each mesh's deviation from the average mesh; metric,
    no zero-mean layer) or "per-mesh" (reference: each chart's own mean and std)."""
    residual_std: float = 1.0
    """Std of the normalised charts under "residual" normalisation. Small values (0.1) match
    the scale of G's output at initialisation (~0.06) and keep the distance between real and
    generated charts near the gradient penalty's unit slope (at 1, 24 charts of 32^2 put them
    ~250 apart and the penalty cannot hold the critic near 1-Lipschitz: GP terms of ~1000)."""
    global_scale: bool = False
    """G also outputs per-chart log-scales and D sees them (per-mesh normalisation only: there
    they restore the scale it removes; under "dataset" the scale is already in the charts)."""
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
    rank_gp_weight: float = 0.0
    """Weight of a penalty mean ||grad_x rank(x_hat)||^2 on D's rank scores at the WGAN-GP
    interpolates (0: off, as the reference). It keeps the ranker from rising along directions
    real meshes never vary in, which G otherwise exploits (r then changes D's score, not the
    attribute)."""
    rank_weight: float = 1.0
    """nu, weight of the generated-pair rank loss in L_G (the real-pair loss in L_D has 1)."""
    rank_ramp_steps: int = 0
    """A schedule for nu: G's attribute terms (``rank_weight``, ``coefficient_rank_weight``
    and ``quantile_weight``) grow linearly from 0 to their values over the first this many GAN
    steps, so G first learns the distribution and then the slider (0: full from step 0)."""
    quantile_weight: float = 0.0
    """Weight in L_G of ``mean(((s(G(z, r)) - S((r + 1) / 2)) / sd)^2)``: s is the attribute
    scorer fitted on the training pairs before the GAN (:mod:`rank3dgan.trained.scorer`), S its
    real training scores' quantile function (clipped to the 2nd-98th percentiles) and sd their
    std, so that G's r means the real data's quantile of the attribute whatever z is (r is then
    identifiable for editing, and uniform r gives the data's own spread). 0: off; basis or
    decoder output only."""
    coefficient_critic_weight: float = 0.0
    """Weight in L_G of a second, MLP critic on G's basis coefficients
    (:mod:`rank3dgan.models.coefficient_critic`; generator_output basis:K only; 0: off). It
    trains with WGAN-GP on the real meshes' coefficients, milliseconds a step."""
    coefficient_critic_steps: int = 1
    """Coefficient-critic steps per generator step."""
    coefficient_critic_widths: tuple[int, ...] = (256, 256)
    """Hidden widths of the coefficient critic's MLP."""
    coefficient_critic_lr: float = 2e-4
    """Adam learning rate of the coefficient critic."""
    coefficient_critic_input: str = "whitened"
    """What the coefficient critic sees: "whitened" coefficients (unit variance each) or
    "metric" ones (scaled by the basis stds, normalised to unit RMS), so that a direction
    counts as much as it moves the mesh and the critic's Wasserstein distance follows the
    per-vertex distance, or "code": the frozen decoder's D-number codes (its encoder applied
    to G's and the real meshes' coefficients; generator_output decoder:D only), where the
    distribution G must match has D dimensions."""
    minibatch_std: bool = False
    """The coefficient critic's WGAN head also sees the batch's feature std (ProGAN's minibatch
    standard deviation), so a collapsed batch is told from a diverse one."""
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
    """Adam learning rate of D."""
    betas: tuple[float, float] = (0.5, 0.9)
    """Adam betas of G, D and E."""
    ema_decay: float = 0.999
    """Decay of the exponential moving average of G's weights (used for samples and output)."""
    encoder_steps: int = 5000
    """Encoder steps after the GAN, with ||G(E(x)) - x||^2 on real charts (G frozen)."""
    encoder_lr: float = 1e-4
    """Adam learning rate of E."""
    encoder_latent_weight: float = 1.0
    """Weight of ||E(G(z, r)) - (z, r)||^2 on generated samples in the encoder loss (anchors
    r on generated meshes, as RankCGAN's encoder); 0 uses only the reconstruction term."""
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
        if self.normalization not in NORMALIZATIONS:
            raise TrainingError(
                f"normalization must be one of {NORMALIZATIONS}, got {self.normalization!r}"
            )
        if self.global_scale and self.normalization != "per-mesh":
            raise TrainingError(
                "global_scale needs normalization='per-mesh' (dataset and residual keep the "
                "scale in the charts); set normalization=per-mesh or global_scale=false"
            )
        if self.basis_size is not None and self.normalization == "per-mesh":
            raise TrainingError(
                "generator_output basis:K needs an affine chart normalisation; set "
                "normalization=residual (or dataset)"
            )
        if self.calibration_scale not in ("quantile", "score"):
            raise TrainingError(
                f"calibration_scale must be 'quantile' or 'score', got {self.calibration_scale!r}"
            )
        if self.snapshot_every < 0:
            raise TrainingError(f"snapshot_every must be >= 0, got {self.snapshot_every}")
        if not self.residual_std > 0:
            raise TrainingError(f"residual_std must be > 0, got {self.residual_std}")
        for name in ("batch_size", "n_critic", "sample_count", "sweep_points", "calibration_codes"):
            if getattr(self, name) < 1:
                raise TrainingError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size < 2:
            raise TrainingError("batch_size must be >= 2 (generated pairs need two samples)")
        for name in ("steps", "epochs", "encoder_steps", "pair_batch_size"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise TrainingError(f"{name} must be >= 0, got {value}")
        if self.basis_size is None:
            on = {"latent_skip": self.latent_skip,
                  "coefficient_critic_weight": self.coefficient_critic_weight > 0,
                  "coefficient_rank_weight": self.coefficient_rank_weight > 0,
                  "least_change_weight": self.least_change_weight > 0,
                  "quantile_weight": self.quantile_weight > 0,
                  "recentre": self.recentre,
                  "chart_critic_every": self.chart_critic_every > 1}  # fmt: skip
            flags = {"latent_skip": "false", "recentre": "false", "chart_critic_every": "1"}
            if any(on.values()):
                fix = " ".join(f"--set {k}={flags.get(k, '0')}" for k, v in on.items() if v)
                raise TrainingError(
                    "generator_output=charts has no basis coefficients for "
                    f"{', '.join(k for k, v in on.items() if v)}; add {fix} (the preset "
                    "cpu-body-charts has them off), or use generator_output=basis:64"
                )
        if self.code_size and not 1 <= self.code_size <= self.decoder_basis_size:
            raise TrainingError(
                f"generator_output decoder:{self.code_size} needs a code of at most "
                f"decoder_basis_size = {self.decoder_basis_size} numbers"
            )
        if self.decoder_steps < 0:
            raise TrainingError(f"decoder_steps must be >= 0, got {self.decoder_steps}")
        if self.quantile_weight < 0:
            raise TrainingError(f"quantile_weight must be >= 0, got {self.quantile_weight}")
        if self.adversarial_loss not in ADVERSARIAL_LOSSES:
            raise TrainingError(
                f"adversarial_loss must be one of {ADVERSARIAL_LOSSES}, got "
                f"{self.adversarial_loss!r}"
            )
        if self.r1_weight < 0 or self.rank_ramp_steps < 0:
            raise TrainingError(
                f"r1_weight and rank_ramp_steps must be >= 0, got {self.r1_weight} and "
                f"{self.rank_ramp_steps}"
            )
        if self.least_change_weight > 0 and not self.pairs_share_z:
            raise TrainingError("least_change_weight needs pairs_share_z=true")
        if self.coefficient_rank_weight > 0 and self.coefficient_critic_weight <= 0:
            raise TrainingError(
                "coefficient_rank_weight needs the coefficient critic "
                "(coefficient_critic_weight > 0)"
            )
        try:
            parse_start(self.latent_start)
        except ValueError as exc:
            raise TrainingError(str(exc)) from None
        if self.coefficient_critic_input not in ("whitened", "metric", "code"):
            raise TrainingError(
                "coefficient_critic_input must be 'whitened', 'metric' or 'code', got "
                f"{self.coefficient_critic_input!r}"
            )
        if self.coefficient_critic_input == "code" and not self.code_size:
            raise TrainingError(
                "coefficient_critic_input=code reads the decoder's codes; it needs "
                "generator_output=decoder:D"
            )
        if self.chart_critic_every > 1 and self.coefficient_critic_weight <= 0:
            raise TrainingError(
                "chart_critic_every > 1 leaves G without a critic on the other steps; set "
                "coefficient_critic_weight > 0 or chart_critic_every=1"
            )
        for name in ("coefficient_critic_steps", "chart_critic_every"):
            if getattr(self, name) < 1:
                raise TrainingError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("coefficient_critic_weight", "coefficient_rank_weight",
                     "least_change_weight"):  # fmt: skip
            if getattr(self, name) < 0:
                raise TrainingError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise TrainingError(f"ema_decay must be in [0, 1), got {self.ema_decay}")

    @property
    def basis_size(self) -> int | None:
        """K of ``generator_output == "basis:K"`` (``decoder_basis_size`` under "decoder:D");
        None for the chart generator.

        Raises:
            TrainingError: a generator_output that is not "charts", "basis:K" or "decoder:D".
        """
        kind, _, size = self.generator_output.partition(":")
        if kind == "charts" and not size:
            return None
        if kind in ("basis", "decoder") and size.isdigit() and int(size) >= 1:
            return int(size) if kind == "basis" else self.decoder_basis_size
        raise TrainingError(
            "generator_output must be 'charts', 'basis:K' or 'decoder:D' with K, D >= 1 (e.g. "
            f"basis:64, decoder:8), got {self.generator_output!r}"
        )

    @property
    def code_size(self) -> int:
        """D of ``generator_output == "decoder:D"``; 0 otherwise."""
        kind, _, size = self.generator_output.partition(":")
        return int(size) if kind == "decoder" and self.basis_size else 0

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
        try:
            return model_config(
                num_charts,
                chart_size,
                num_attributes,
                tuple(self.generator_widths),
                tuple(self.critic_widths),
                latent_dim=self.latent_dim,
                base_convs=self.base_convs,
                convs_per_block=self.convs_per_block,
                top_convs=self.top_convs,
                projection=self.projection,
                landmark_start_epoch=landmark,
                landmark_gamma=self.landmark_gamma,
                chart_kind=chart_kind,
                global_scale=self.global_scale,
                zero_mean=self.normalization == "per-mesh",
                output="charts" if self.basis_size is None else "basis",
                basis_size=self.basis_size or 64,
                mlp_widths=tuple(self.mlp_widths),
                latent_skip=self.latent_skip,
                latent_start=self.latent_start if self.latent_skip else "gaussian",
                code_size=self.code_size,
                decoder_widths=tuple(self.decoder_widths),
            )
        except (ValueError, TypeError) as exc:
            raise TrainingError(f"model configuration: {exc}") from None


def model_config_from_dict(data: dict[str, Any]) -> ModelConfig:
    """Rebuild a ModelConfig from ``dataclasses.asdict`` output (lists back to tuples)."""

    def fix(d: dict[str, Any]) -> dict[str, Any]:
        return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}

    return ModelConfig(
        GeneratorConfig(**fix(data["generator"])), CriticConfig(**fix(data["critic"]))
    )


def config_to_dict(config: TrainConfig) -> dict[str, Any]:
    """JSON-friendly form of a config (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of :func:`config_to_dict`."""
    return apply_overrides(TrainConfig(), {k: v for k, v in data.items()})


def apply_overrides(config: TrainConfig, overrides: dict[str, Any] | None) -> TrainConfig:
    """``config`` with some fields replaced, each value coerced to the field's kind.

    Raises:
        TrainingError: an unknown field or a value of the wrong kind.
    """
    if not overrides:
        return config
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
