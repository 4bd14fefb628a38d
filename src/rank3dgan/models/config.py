"""Network configurations (frozen dataclasses); a training configuration builds its
:class:`ModelConfig` with :func:`model_config` (:mod:`rank3dgan.trained.config`).

Each field carries a docstring right below it (the CLI can read them for ``--help``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rank3dgan.models.latent_start import parse_start, spare_latents


@dataclass(frozen=True)
class GeneratorConfig:
    """Generator G(z, r) -> charts (B, K, 3, n, n)."""

    num_charts: int = 16
    """K, charts per mesh (16 for the reference human structure, 1 for faces)."""
    chart_size: int = 64
    """n, chart resolution; a power of two >= 4."""
    chart_kind: str = "sphere"
    """Chart symmetry group: "sphere" (C4) or "disk" (reflections, for faces)."""
    num_attributes: int = 1
    """A, ranked attributes; r ~ U(-1, 1)^A is appended to z (0 gives an unconditional GAN)."""
    latent_dim: int = 128
    """Dimension of z ~ N(0, I)."""
    widths: tuple[int, ...] = (1536, 768, 384, 192, 96)
    """Channels at 4x4, 8x8, ..., n x n (log2(n/4) + 1 entries)."""
    base_convs: int = 1
    """3x3 convolutions at 4x4 right after the linear layer (reference 1)."""
    convs_per_block: int = 2
    """3x3 convolutions after each x2 upsampling (reference 2)."""
    projection: str = "max"
    """Orbit reduction of the projection layer: "max" (reference) or "mean" (linear)."""
    landmark_gamma: float = 10.0
    """Weight of the sqrt(gamma) scale prior in the landmark consistency layer."""
    landmark_start_epoch: int | None = 50
    """Epoch from which the landmark consistency layer is active; None removes the layer."""

    output: str = "charts"
    """What G makes: "charts" (the reference's convolutional chart generator) or "basis"
    (an MLP emits ``basis_size`` coefficients of the training set's PCA basis; the charts
    are W (mean + B c), normalised; see :mod:`rank3dgan.models.basis`)."""
    basis_size: int = 64
    """K, basis directions (``output == "basis"``)."""
    mlp_widths: tuple[int, ...] = (256, 256)
    """Hidden widths of the basis generator's MLP (``output == "basis"``)."""
    latent_skip: bool = False
    """Basis output: add z's first m = min(latent_dim, basis_size) entries to the MLP's first
    m coefficients, so G starts as the Gaussian on the leading whitened coefficients (the
    data's own mean and covariance there) and the GAN learns the rest."""
    latent_start: str = "gaussian"
    """With ``latent_skip``: the fixed map of z the MLP's output is added to, "gaussian",
    "marginals" or "conditional:N" (:mod:`rank3dgan.models.latent_start`)."""

    def __post_init__(self) -> None:
        _check_sizes(self.chart_size, self.widths, "generator")
        if self.output not in ("charts", "basis"):
            raise ValueError(f"output must be 'charts' or 'basis', got {self.output!r}")
        if self.output == "basis" and self.basis_size < 1:
            raise ValueError(f"basis_size must be >= 1, got {self.basis_size}")
        if self.latent_skip and self.output != "basis":
            raise ValueError(f"latent_skip needs basis output, got output {self.output!r}")
        if parse_start(self.latent_start)[0] != "gaussian":
            if not self.latent_skip:
                raise ValueError(f"latent_start {self.latent_start!r} needs latent_skip")
            m = min(self.latent_dim, self.basis_size)
            if self.latent_dim < m + spare_latents(self.latent_start):
                raise ValueError(
                    f"latent_start {self.latent_start!r} reads z[:, {m}] as its selector; "
                    f"latent_dim must be > {m}, got {self.latent_dim}"
                )
        if self.chart_kind not in ("sphere", "disk"):
            raise ValueError(f"chart_kind must be 'sphere' or 'disk', got {self.chart_kind!r}")
        if self.projection not in ("max", "mean"):
            raise ValueError(f"projection must be 'max' or 'mean', got {self.projection!r}")
        if self.convs_per_block < 1 or self.base_convs < 0:
            raise ValueError("convs_per_block must be >= 1 and base_convs >= 0")


@dataclass(frozen=True)
class CriticConfig:
    """Critic D(x) -> (WGAN score (B,), rank scores (B, A)); also the encoder's body."""

    num_charts: int = 16
    """K, charts per mesh; the input has 3K channels."""
    chart_size: int = 64
    """n, chart resolution; a power of two >= 4."""
    num_attributes: int = 1
    """A, outputs of the rank head."""
    widths: tuple[int, ...] = (96, 192, 384, 768, 1536)
    """Channels at n x n (after the 1x1 input conv), n/2, ..., 4x4 (log2(n/4) + 1 entries)."""
    convs_per_block: int = 2
    """3x3 convolutions before each 2x2 average pooling (reference 2)."""
    top_convs: int = 1
    """3x3 convolutions at 4x4 before the 4x4 valid convolution (reference 1)."""
    negative_slope: float = 0.2
    """Slope of the LeakyReLU."""

    def __post_init__(self) -> None:
        _check_sizes(self.chart_size, self.widths, "critic")
        if self.convs_per_block < 1 or self.top_convs < 0:
            raise ValueError("convs_per_block must be >= 1 and top_convs >= 0")

    @property
    def feature_dim(self) -> int:
        """Size of the shared feature the heads read (the last width)."""
        return self.widths[-1]


@dataclass(frozen=True)
class ModelConfig:
    """Generator, critic and encoder of one Rank3DGAN model."""

    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    """The generator."""
    critic: CriticConfig = field(default_factory=CriticConfig)
    """The critic; the encoder reuses its architecture with an output of latent_dim + A."""

    def __post_init__(self) -> None:
        g, d = self.generator, self.critic
        for name in ("num_charts", "chart_size", "num_attributes"):
            if getattr(g, name) != getattr(d, name):
                raise ValueError(
                    f"generator and critic disagree on {name}: {getattr(g, name)} vs "
                    f"{getattr(d, name)}"
                )


def _check_sizes(chart_size: int, widths: tuple[int, ...], what: str) -> None:
    if chart_size < 4 or chart_size & (chart_size - 1):
        raise ValueError(f"{what}: chart_size must be a power of two >= 4, got {chart_size}")
    levels = chart_size.bit_length() - 3  # log2(n / 4)
    if len(widths) != levels + 1:
        raise ValueError(
            f"{what}: chart_size {chart_size} needs {levels + 1} widths (4x4 .. {chart_size}^2), "
            f"got {len(widths)}: {widths}"
        )


def model_config(
    num_charts: int,
    chart_size: int,
    num_attributes: int,
    generator_widths: tuple[int, ...],
    critic_widths: tuple[int, ...],
    **options: object,
) -> ModelConfig:
    """Build a consistent ModelConfig; ``options`` go to whichever config has the field.

    Args:
        num_charts: K.
        chart_size: n.
        num_attributes: A.
        generator_widths: G widths from 4x4 to n x n.
        critic_widths: D widths from n x n to 4x4.
        **options: other fields, e.g. ``convs_per_block=1`` (applied to both) or
            ``base_convs=0`` (generator only).

    Returns:
        The model configuration.
    """
    shared = dict(num_charts=num_charts, chart_size=chart_size, num_attributes=num_attributes)
    g_fields, d_fields = GeneratorConfig.__dataclass_fields__, CriticConfig.__dataclass_fields__
    unknown = set(options) - set(g_fields) - set(d_fields)
    if unknown:
        raise TypeError(f"unknown model options {sorted(unknown)}")
    g_opts = {k: v for k, v in options.items() if k in g_fields}
    d_opts = {k: v for k, v in options.items() if k in d_fields}
    return ModelConfig(
        generator=GeneratorConfig(widths=generator_widths, **shared, **g_opts),
        critic=CriticConfig(widths=critic_widths, **shared, **d_opts),
    )
