"""Generator, critic and encoder: shapes, exact output properties, gradients, parameter counts."""

from dataclasses import replace

import pytest
import torch

from rank3dgan.charts.symmetry import orbit
from rank3dgan.models import (
    Critic,
    CriticConfig,
    Encoder,
    Generator,
    GeneratorConfig,
    LandmarkStructure,
    ModelConfig,
    build_models,
    count_parameters,
    model_config,
    solve_scale_translation,
    triplet_landmark_pixels,
)

TINY = model_config(
    3, 8, 2, (16, 8), (8, 16), latent_dim=8, convs_per_block=1, landmark_start_epoch=0
)
"""3 charts at 8^2, two attributes: a few thousand parameters."""
TRIPLETS = [(0, 1, 2), (1, 2, 3), (2, 3, 0)]


def tiny_structure(n: int = 8) -> LandmarkStructure:
    return LandmarkStructure(triplet_landmark_pixels(TRIPLETS, n), 3, n)


def tiny_models(**options):
    g_cfg = replace(TINY.generator, **options)
    torch.manual_seed(0)
    chart_std = torch.tensor([1.0, 0.5, 2.0])
    return Generator(g_cfg, tiny_structure(), chart_std), Critic(TINY.critic), g_cfg


def sample(cfg: GeneratorConfig, batch: int = 4):
    z = torch.randn(batch, cfg.latent_dim)
    r = torch.rand(batch, cfg.num_attributes) * 2 - 1
    return z, r


def assert_landmark_consistent(s: LandmarkStructure, charts: torch.Tensor) -> None:
    """An exact per-chart scale-translation fit makes every landmark's copies coincide."""
    slots = s.gather(charts.double())
    scale, shift = solve_scale_translation(slots, s, 0, 0.0, torch.ones(3))
    aligned = scale[:, s.slot_chart, None] * slots + shift[:, s.slot_chart]
    for landmark in range(s.num_landmarks):
        group = aligned[:, s.slot_landmark == landmark]
        torch.testing.assert_close(group, group[:, :1].expand_as(group), rtol=0, atol=1e-5)


@pytest.mark.parametrize("projection", ["max", "mean"])
def test_generator_output_is_invariant_and_landmark_consistent(projection):
    g, _, cfg = tiny_models(projection=projection, landmark_gamma=0.0)
    g.eval()
    charts, verts, coefficients = g(*sample(cfg))
    assert verts is None and coefficients is None  # the chart generator makes no mesh
    assert charts.shape == (4, 3, 3, 8, 8)
    for image in orbit(charts, "sphere"):
        assert torch.equal(image, charts)
    assert_landmark_consistent(g.landmarks.structure, charts)


def test_chart_offset_makes_the_offset_charts_landmark_consistent():
    """Residual normalisation: G makes deviations from the mean chart, and the landmark layer
    must act on deviation + mean (an affine image of the mesh), not on the deviation alone."""
    from rank3dgan.models.projection import SymmetryProjection

    cfg = replace(TINY.generator, landmark_gamma=0.0)
    offset = SymmetryProjection("sphere", "mean")(torch.randn(1, 3, 3, 8, 8))[0]
    torch.manual_seed(0)
    g = Generator(cfg, tiny_structure(), torch.tensor([1.0, 0.5, 2.0]), offset).eval()
    charts = g(*sample(cfg)).charts + offset
    for image in orbit(charts, "sphere"):
        torch.testing.assert_close(image, charts, rtol=0, atol=1e-6)
    assert_landmark_consistent(g.landmarks.structure, charts)
    assert "chart_offset" not in g.state_dict()  # rebuilt from the normaliser on loading
    with pytest.raises(ValueError, match="chart_offset must have shape"):
        Generator(cfg, tiny_structure(), None, offset[:2])


def test_landmark_layer_follows_the_epoch():
    g, _, cfg = tiny_models(landmark_start_epoch=3)
    g.eval()
    z, r = sample(cfg)
    before = g(z, r).charts
    g.set_epoch(3)
    after = g(z, r).charts
    assert not torch.allclose(before, after)
    g.set_epoch(0)
    assert torch.equal(g(z, r).charts, before)


def test_disk_generator_without_landmarks_is_reflection_invariant():
    cfg = replace(TINY.generator, num_charts=1, chart_kind="disk", landmark_start_epoch=None)
    g = Generator(cfg)
    charts = g(*sample(cfg)).charts
    assert charts.shape == (4, 1, 3, 8, 8)
    for image in orbit(charts, "disk"):
        assert torch.equal(image, charts)


def test_every_parameter_gets_a_gradient_through_generator_and_critic():
    g, d, cfg = tiny_models()
    g.train()
    out = g(*sample(cfg))
    critic = d(out.charts)
    (critic.score.sum() + critic.rank.sum()).backward()
    for name, p in [*g.named_parameters(), *d.named_parameters()]:
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_critic_and_encoder_shapes_and_layouts():
    d = Critic(TINY.critic)
    x = torch.randn(5, 3, 3, 8, 8)
    out = d(x)
    assert out.score.shape == (5,) and out.rank.shape == (5, 2)
    flat = d(x.reshape(5, 9, 8, 8))
    assert torch.equal(flat.score, out.score)
    e = Encoder(TINY.critic, latent_dim=8)
    z, r = e(x)
    assert z.shape == (5, 8) and r.shape == (5, 2)


def test_critic_input_errors():
    d = Critic(TINY.critic)
    with pytest.raises(ValueError, match="expected charts"):
        d(torch.randn(2, 4, 3, 8, 8))
    with pytest.raises(ValueError, match="expected z"):
        Generator(TINY.generator, tiny_structure())(torch.randn(2, 5), torch.randn(2, 2))
    with pytest.raises(ValueError, match="LandmarkStructure"):
        Generator(TINY.generator)


def test_config_validation():
    with pytest.raises(ValueError, match="power of two"):
        GeneratorConfig(chart_size=48)
    with pytest.raises(ValueError, match="widths"):
        CriticConfig(chart_size=32)
    with pytest.raises(ValueError, match="disagree on num_charts"):
        ModelConfig(GeneratorConfig(num_charts=3), CriticConfig())
    with pytest.raises(TypeError, match="unknown model options"):
        model_config(1, 4, 1, (8,), (8,), colour="red")


def test_state_dict_round_trip():
    g, _, _ = tiny_models()
    fresh = Generator(g.config, tiny_structure())
    fresh.load_state_dict(g.state_dict())
    assert torch.equal(fresh.landmarks.chart_std, g.landmarks.chart_std)


def counts(cfg: ModelConfig) -> tuple[int, int]:
    with torch.device("meta"):
        structure = None
        if cfg.generator.landmark_start_epoch is not None:
            k, n = cfg.generator.num_charts, cfg.generator.chart_size
            triplets = [(i, (i + 1) % k, (i + 2) % k) for i in range(k)]
            structure = LandmarkStructure(triplet_landmark_pixels(triplets, n), k, n)
        models = build_models(cfg, structure)
        return count_parameters(models.generator), count_parameters(models.critic)


PAPER = {
    # The paper's human model: 16 charts at 64^2.
    "body64": model_config(16, 64, 1, (1536, 768, 384, 192, 96), (96, 192, 384, 768, 1536)),
    # The paper's face model: one disk chart at 128^2, no landmark layer.
    "face128": model_config(
        1, 128, 1, (1536, 768, 384, 192, 96, 48), (48, 96, 192, 384, 768, 1536),
        chart_kind="disk", landmark_start_epoch=None,
    ),
}  # fmt: skip


@pytest.mark.parametrize(
    ("name", "generator_millions", "critic_millions"),
    [("body64", 45.6, 80.1), ("face128", 45.6, 80.2)],
)
def test_parameter_counts_match_the_paper(name, generator_millions, critic_millions):
    g, d = counts(PAPER[name])
    assert g / 1e6 == pytest.approx(generator_millions, rel=0.01)
    assert d / 1e6 == pytest.approx(critic_millions, rel=0.01)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_forward_backward_on_cuda():
    g, d, cfg = tiny_models()
    g, d = g.cuda(), d.cuda()
    z, r = sample(cfg)
    out = g(z.cuda(), r.cuda())
    critic = d(out.charts)
    critic.score.sum().backward()
    assert out.charts.is_cuda and g.linear.weight.grad is not None
