"""The PCA basis and the basis generator: exact on data in the span, charts that are the
normalised charts of the generator's own mesh."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.models.basis import BasisGenerator, LinearBasis
from rank3dgan.models.config import GeneratorConfig


def low_rank_meshes(n: int, v: int, rank: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    mean = torch.randn(v, 3, generator=g)
    dirs = torch.randn(rank, v * 3, generator=g)
    coef = torch.randn(n, rank, generator=g) * torch.arange(rank, 0, -1)
    return (mean.reshape(-1) + coef @ dirs).reshape(n, v, 3)


def test_basis_is_exact_on_meshes_in_its_span():
    verts = low_rank_meshes(50, 30, 5)
    basis = LinearBasis.fit(verts, 5)
    assert basis.explained == pytest.approx(1.0, abs=1e-6)
    back = basis.meshes(basis.coefficients(verts))
    torch.testing.assert_close(back, verts, atol=1e-4, rtol=0)
    comps = basis.components.reshape(5, -1)
    torch.testing.assert_close(comps @ comps.T, torch.eye(5), atol=1e-5, rtol=0)
    # Whitened: unit variance over the training set, directions sorted by variance.
    c = basis.coefficients(verts)
    torch.testing.assert_close(c.var(0), torch.ones(5), atol=1e-3, rtol=0)
    assert torch.all(basis.std[:-1] >= basis.std[1:])
    again = LinearBasis.from_state(basis.state())
    torch.testing.assert_close(again.meshes(c), back)


@pytest.mark.parametrize("n, v", [(40, 30), (120, 20)])  # fewer meshes than coordinates, more
def test_basis_is_the_svd_pca(n, v):
    """Against the obvious PCA, an SVD of the centred meshes: the same variances, the same
    directions up to sign, the same explained share; a smaller size asked later is its prefix."""
    g = torch.Generator().manual_seed(3)
    verts = low_rank_meshes(n, v, 12) + 0.01 * torch.randn(n, v, 3, generator=g)
    basis = LinearBasis.fit(verts, 10)
    x = verts.reshape(n, -1).double()
    _, s, vh = torch.linalg.svd(x - x.mean(0), full_matrices=False)
    var = s**2 / (n - 1)
    torch.testing.assert_close(basis.std.double() ** 2, var[:10], rtol=1e-5, atol=0)
    overlap = basis.components.reshape(10, -1).double() @ vh[:10].T
    torch.testing.assert_close(overlap.abs(), torch.eye(10, dtype=torch.float64), atol=1e-5, rtol=0)
    assert basis.explained == pytest.approx(float(var[:10].sum() / var.sum()), rel=1e-6)
    small = LinearBasis.fit(verts.double(), 4)  # remembered: the first 4 of the same PCA
    torch.testing.assert_close(small.components, basis.components[:4])
    torch.testing.assert_close(small.std, basis.std[:4])


def test_directions_beyond_the_data_rank_stay_orthonormal():
    basis = LinearBasis.fit(low_rank_meshes(30, 10, 3, seed=5), 6)  # rank 3, 6 asked
    comps = basis.components.reshape(6, -1)
    assert torch.isfinite(comps).all()
    torch.testing.assert_close(comps @ comps.T, torch.eye(6), atol=1e-5, rtol=0)
    assert basis.explained == pytest.approx(1.0, abs=1e-6)


def test_basis_size_is_checked():
    with pytest.raises(ValueError, match="basis size"):
        LinearBasis.fit(low_rank_meshes(4, 3, 2), 4)


def test_basis_generator_charts_are_the_normalised_charts_of_its_mesh(
    sphere_mesh, sphere_structure
):
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.charts.normalize import ChartNormalizer
    from rank3dgan.geometry.torch_ops import sample_charts, to_torch_sparse

    verts0, faces = sphere_mesh
    n = 8
    ops = build_chart_operators(verts0, faces, sphere_structure, n)
    w = to_torch_sparse(ops.sampling)
    g = torch.Generator().manual_seed(1)
    base = torch.from_numpy(np.asarray(verts0, np.float32))
    meshes = base * (1 + 0.1 * torch.randn(40, 1, 3, generator=g))  # (40, V, 3)
    meshes = meshes + 0.01 * torch.randn(40, *base.shape, generator=g)
    norm = ChartNormalizer.fit(sample_charts(w, meshes, n), "residual", target_std=0.05)
    basis = LinearBasis.fit(meshes, 6)
    k = sphere_structure.n_charts
    cfg = GeneratorConfig(
        num_charts=k, chart_size=n, num_attributes=1, latent_dim=4, widths=(8, 8),
        output="basis", basis_size=6, mlp_widths=(16,),
    )  # fmt: skip
    G = BasisGenerator(cfg, basis, w, norm.normalize)
    out = G(torch.randn(3, 4), torch.rand(3, 1))
    assert out.charts.shape == (3, k, 3, n, n) and out.verts.shape == (3, *base.shape)
    expected = norm.normalize(sample_charts(w, out.verts, n))
    torch.testing.assert_close(out.charts, expected, atol=1e-4, rtol=1e-4)
    # The coefficients it reports are the mesh's own; its meshes alone are forward's.
    torch.testing.assert_close(basis.meshes(out.coefficients), out.verts, atol=1e-5, rtol=0)
    zr = torch.randn(5, 4, generator=g), torch.rand(5, 1, generator=g)
    assert torch.equal(G.meshes(*zr), G(*zr).verts)
    assert torch.equal(G.coefficients(torch.randn(3, 4, generator=torch.Generator().manual_seed(1)),
                                      torch.zeros(3, 1)),
                       G(torch.randn(3, 4, generator=torch.Generator().manual_seed(1)),
                         torch.zeros(3, 1)).coefficients)  # fmt: skip
    # Gradients reach the MLP through the charts.
    out.charts.sum().backward()
    assert all(p.grad is not None for p in G.parameters())
    # The basis buffers are rebuilt, not saved: the state dict holds the MLP only.
    assert all(key.startswith("mlp.") for key in G.state_dict())


def test_conditional_start_path_is_what_g_makes_with_its_mlp_at_zero(sphere_mesh, sphere_structure):
    """The least-change penalty charges G's pairs for c - start_path: with the MLP's output at
    zero, G is its conditional start, r still moves it, and nothing is charged."""
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.geometry.torch_ops import to_torch_sparse
    from rank3dgan.models.latent_start import LatentStart

    verts0, faces = sphere_mesh
    ops = build_chart_operators(verts0, faces, sphere_structure, 8)
    g = torch.Generator().manual_seed(2)
    base = torch.from_numpy(np.asarray(verts0, np.float32))
    meshes = base * (1 + 0.1 * torch.randn(60, 1, 3, generator=g))
    basis = LinearBasis.fit(meshes, 4)
    values = basis.coefficients(meshes)
    common = dict(
        num_charts=sphere_structure.n_charts, chart_size=8, num_attributes=1, latent_dim=5,
        widths=(8, 8), output="basis", basis_size=4, mlp_widths=(16,), latent_skip=True,
    )  # fmt: skip
    start = LatentStart("conditional:2", 4, 1).fit(values, scores=values[:, :1])
    G = BasisGenerator(
        GeneratorConfig(**common, latent_start="conditional:2"), basis,
        to_torch_sparse(ops.sampling), lambda c: c, start=start,
    )  # fmt: skip
    with torch.no_grad():
        G.mlp[-1].weight.zero_()
        G.mlp[-1].bias.zero_()
    z = torch.randn(5, 5, generator=g)
    low, high = torch.full((5, 1), -1.0), torch.full((5, 1), 1.0)
    torch.testing.assert_close(G.coefficients(z, high), G.start_path(z, high))
    assert float((G.coefficients(z, high) - G.coefficients(z, low)).norm(dim=1).min()) > 1
    marginal = BasisGenerator(
        GeneratorConfig(**common, latent_start="marginals"), basis,
        to_torch_sparse(ops.sampling), lambda c: c,
    )  # fmt: skip
    assert marginal.start_path(z, high) is None
