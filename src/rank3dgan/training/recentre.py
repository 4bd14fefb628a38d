"""Re-centring a trained basis generator on the real data's mean.

A ranked generator's random samples can share one offset from the real meshes' mean that no
critic removes: a 600-step body-weight model's mean sample sat 2.2 mm (mean per vertex,
mostly in depth) from the real mean over 4,096 draws. Per-vertex realism barely sees it, but
the chart FCN's features do: mean-FID is almost all the distance between feature means, and
re-centring took the model's figure from 0.0058 to 0.0035 (four draws of 2,000 samples; the
unconditional GAN of the same recipe 0.0021, real vs real 0.0022;
``benchmarks/results/mean_fid_draws_body_weight.json``). No single rank term is the cause
(switching off the chart critic's rank term, the coefficient critic's, the quantile loss or
the least-change penalty in 600-step runs leaves an offset each; ``models/README.md``).

After the GAN phase, :func:`fit_offset` measures G's mean whitened coefficient over z ~
N(0, I) and r ~ U(-1, 1)^A (the distribution G trained on) against the real training
meshes' mean coefficient, and the generator subtracts the difference from every output
(``BasisGenerator.coefficient_offset``). It is a fitted first moment, like the slider's
calibration: G's r-dependence, and so the slider, is unchanged, and it is fitted before the
calibration and the encoder, which then see the re-centred G.
"""

from __future__ import annotations

import torch
from torch import Tensor


@torch.no_grad()
def fit_offset(
    generator,
    real_coefficients: Tensor,
    num_attributes: int,
    count: int = 4096,
    seed: int = 0,
    batch: int = 1024,
) -> tuple[Tensor, dict]:
    """The coefficient offset that puts G's mean sample on the real training meshes' mean.

    Args:
        generator: a ``BasisGenerator`` (its ``coefficient_offset`` is ignored: the fit is
            of the raw G).
        real_coefficients: whitened coefficients of the real training meshes, (N, K).
        num_attributes: A, the columns of r.
        count: draws of (z, r) the mean is taken over.
        seed: seeds z and r.
        batch: draws per forward pass.

    Returns:
        The offset (K,) to store in ``coefficient_offset``, and a JSON-able record: its size
        in whitened units and as the mean per-vertex displacement it removes, in mm.
    """
    previous = generator.coefficient_offset.clone()
    generator.coefficient_offset.zero_()
    device = generator.coefficient_offset.device
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(count, generator.config.latent_dim, generator=g)
    r = torch.rand(count, num_attributes, generator=g) * 2 - 1
    total = torch.zeros_like(previous, dtype=torch.float64)
    for s in range(0, count, batch):
        zs, rs = z[s : s + batch].to(device), r[s : s + batch].to(device)
        total += generator.coefficients(zs, rs if num_attributes else None).double().sum(0)
    generator.coefficient_offset.copy_(previous)
    offset = (total / count - real_coefficients.double().mean(0).to(device)).float()
    shift = torch.einsum("k,kvc->vc", offset, generator.mesh_basis)  # (V, 3) metres
    record = {
        "count": count,
        "whitened_norm": float(offset.norm()),
        "mean_vertex_shift_mm": float(shift.norm(dim=1).mean() * 1000),
    }
    return offset, record
