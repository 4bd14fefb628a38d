"""The sizes and seeds of one ``evaluate`` run (:class:`EvalConfig`), shared by its sections."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EvalConfig:
    """Sizes and seeds of one evaluation."""

    n_samples: int = 256
    """Generated meshes for mean-FID, KID and the distribution metrics."""
    sweep_latents: int = 16
    """M, latents z per attribute sweep."""
    sweep_steps: int = 9
    """K, values of r from -1 to 1 per sweep."""
    fid_draws: int = 8
    """Random draws of the matched mean-FID and its real floor (mean and SD reported): one
    draw of a few hundred meshes is too noisy to rank systems by (real vs real ranged 0.0015
    to 0.031 over eight draws of 300 bodies, benchmarks/results/mean_fid_draws_*.json)."""
    kid_subsets: int = 100
    """Random subsets for KID and its standard error."""
    kid_subset_size: int = 1000
    """Largest KID subset."""
    gap_bins: int = 4
    """Equal-count bins of the attribute gap for the ranking accuracy."""
    max_train_reference: int = 2000
    """Training meshes (at most) for nearest-real distances, the ridge fit and data spreads."""
    fcn_steps: int = 400
    """Steps of the quick FCN trained when none is given."""
    batch: int = 64
    """Meshes per forward pass."""
    editing_meshes: int = 40
    """Held-out meshes encoded for the editing section's Spearman of r* and round trip (0:
    no editing section)."""
    editing_pairs: int = 10
    """Heavy/light held-out pairs the editing section transfers, both ways."""
    editing_edits: int = 8
    """Held-out meshes the editing section edits to each measured ``--to`` value."""
    seed: int = 0
    """Seeds z, r and every subset draw."""
