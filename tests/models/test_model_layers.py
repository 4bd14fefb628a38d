"""Periodic layers and the symmetry projection: equivariance, invariance, idempotence, gradients."""

import math

import pytest
import torch
from torch.nn import functional as F

from rank3dgan.charts.symmetry import orbit, reflect_disk, rotate_sphere
from rank3dgan.models.layers import (
    circular_conv,
    count_parameters,
    periodic_upsample2x,
    reference_init_,
)
from rank3dgan.models.projection import SymmetryProjection, orbit_images

GROUP = [
    ("sphere", lambda x: rotate_sphere(x, 1)),
    ("disk", lambda x: reflect_disk(x, rows=True, cols=False)),
    ("disk", lambda x: reflect_disk(x, rows=False, cols=True)),
]


def reference_upsample(x: torch.Tensor) -> torch.Tensor:
    """The reference recipe: circular pad right/bottom, resize with align_corners, crop."""
    s = x.shape[-1]
    padded = F.pad(x, (0, 1, 0, 1), mode="circular")
    big = F.interpolate(padded, size=(2 * s + 1, 2 * s + 1), mode="bilinear", align_corners=True)
    return big[..., : 2 * s, : 2 * s]


def test_circular_conv_equals_manual_wrap_padding_and_is_translation_equivariant():
    torch.manual_seed(0)
    conv = circular_conv(3, 5)
    x = torch.randn(2, 3, 8, 8, dtype=torch.float64)
    conv = conv.double()
    manual = F.conv2d(F.pad(x, (1, 1, 1, 1), mode="circular"), conv.weight, conv.bias)
    torch.testing.assert_close(conv(x), manual, rtol=0, atol=1e-12)
    shifted = torch.roll(x, shifts=(3, -2), dims=(-2, -1))
    torch.testing.assert_close(
        conv(shifted), torch.roll(conv(x), (3, -2), (-2, -1)), rtol=0, atol=1e-12
    )


def test_circular_conv_rejects_even_kernels():
    with pytest.raises(ValueError, match="odd kernel"):
        circular_conv(1, 1, 4)


def test_upsample_matches_reference_and_keeps_pixels():
    torch.manual_seed(0)
    x = torch.randn(2, 3, 8, 8, dtype=torch.float64)
    up = periodic_upsample2x(x)
    assert up.shape == (2, 3, 16, 16)
    torch.testing.assert_close(up, reference_upsample(x), rtol=0, atol=1e-12)
    assert torch.equal(up[..., ::2, ::2], x)  # pixel i -> 2i exactly
    # the seam: last odd column is the mean of the last and the first column
    torch.testing.assert_close(up[..., ::2, -1], 0.5 * (x[..., -1] + x[..., 0]))


def test_upsample_is_equivariant_to_shifts_and_chart_symmetries():
    torch.manual_seed(1)
    x = torch.randn(2, 4, 8, 8, dtype=torch.float64)
    torch.testing.assert_close(
        periodic_upsample2x(torch.roll(x, (1, 3), (-2, -1))),
        torch.roll(periodic_upsample2x(x), (2, 6), (-2, -1)),
    )
    for _, g in GROUP:
        torch.testing.assert_close(periodic_upsample2x(g(x)), g(periodic_upsample2x(x)))


def test_reference_init_std():
    conv = circular_conv(64, 64)
    reference_init_(conv)
    expected = math.sqrt(4.0 / (2 * 64 * 9))
    assert abs(conv.weight.std().item() - expected) / expected < 0.02
    assert torch.equal(conv.bias, torch.zeros_like(conv.bias))
    assert count_parameters(conv) == 64 * 64 * 9 + 64


@pytest.mark.parametrize("reduce", ["max", "mean"])
@pytest.mark.parametrize("kind", ["sphere", "disk"])
@pytest.mark.parametrize("shape", [(2, 3, 3, 8, 8), (2, 9, 8, 8)])
def test_projection_is_bitwise_invariant_and_idempotent(kind, reduce, shape):
    torch.manual_seed(0)
    layer = SymmetryProjection(kind, reduce)
    y = layer(torch.randn(shape))
    assert y.shape == shape
    for image in orbit(y, kind):
        assert torch.equal(image, y)
    assert torch.equal(layer(y), y)


def test_mean_projection_is_the_orthogonal_projection():
    torch.manual_seed(0)
    layer = SymmetryProjection("sphere", "mean")
    x, y = torch.randn(2, 6, 8, 8, dtype=torch.float64).unbind(0)
    # self-adjoint: <Px, y> = <x, Py>
    torch.testing.assert_close((layer(x) * y).sum(), (x * layer(y)).sum())
    torch.testing.assert_close(layer(x), torch.stack(orbit(x, "sphere")).mean(0))


def test_max_projection_is_the_orbit_max_and_routes_gradients_to_the_argmax():
    torch.manual_seed(0)
    x = torch.randn(1, 3, 8, 8, requires_grad=True)
    y = SymmetryProjection("sphere", "max")(x)
    assert torch.equal(y, torch.stack(orbit(x, "sphere")).amax(0))
    y.sum().backward()
    assert x.grad.sum().item() == pytest.approx(y.numel())
    assert set(x.grad.unique().tolist()) <= {0.0, 1.0, 2.0, 3.0, 4.0}


def test_disk_projection_is_not_torch_flip():
    """The reference's face bug: invariance under k -> n-1-k is the wrong group."""
    torch.manual_seed(0)
    y = SymmetryProjection("disk", "mean")(torch.randn(1, 3, 8, 8))
    assert not torch.allclose(torch.flip(y, dims=(-1,)), y)


def test_projection_rejects_unknown_options():
    with pytest.raises(ValueError, match="chart kind"):
        SymmetryProjection("torus")
    with pytest.raises(ValueError, match="reduction"):
        SymmetryProjection("sphere", "median")


@pytest.mark.parametrize("kind", ["sphere", "disk"])
def test_orbit_images_equal_the_symmetry_modules_orbit(kind):
    x = torch.randn(2, 3, 8, 8)
    for fast, slow in zip(orbit_images(x, kind), orbit(x, kind), strict=True):
        assert torch.equal(fast, slow)
