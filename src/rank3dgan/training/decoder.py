"""Train the coefficient autoencoder of ``generator_output=decoder:D`` before the GAN."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from rank3dgan.data.pairs import TRAIN
from rank3dgan.models.autoencoder import CoefficientAutoencoder, fit_autoencoder
from rank3dgan.models.basis import LinearBasis
from rank3dgan.trained.config import TrainConfig
from rank3dgan.training.data import ChartData


def train_decoder(
    config: TrainConfig, basis: LinearBasis, data: ChartData, device: torch.device, verbose: bool
) -> tuple[CoefficientAutoencoder, dict]:
    """Fit the autoencoder on the training meshes' whitened coefficients.

    Every process fits the same network (same seed, same data), so no broadcast is needed.

    Args:
        config: the run's config (``code_size``, ``decoder_widths``, ``decoder_steps``, seed).
        basis: the training set's basis.
        data: the run's data (its meshes and split).
        device: where to train.
        verbose: print the reconstruction errors.

    Returns:
        The frozen autoencoder and its measurements (``AutoencoderFit`` as a dict: train and
        held-out per-vertex RMS error in mm, and PCA at the same size on the held-out meshes).
    """
    split = data.dataset.mesh_split
    train = basis.coefficients(data.verts[torch.from_numpy(np.flatnonzero(split == TRAIN))])
    held = basis.coefficients(data.verts[torch.from_numpy(np.flatnonzero(split != TRAIN))])
    autoencoder, fit = fit_autoencoder(
        train.to(device),
        basis.std.to(device),
        basis.mean.shape[0],
        config.code_size,
        tuple(config.decoder_widths),
        config.decoder_steps,
        holdout=held.to(device),
        seed=config.seed,
    )
    record = dataclasses.asdict(fit)
    if verbose:
        held_text = (
            f", held-out {fit.holdout_mm:.2f} mm (PCA with {config.code_size} directions: "
            f"{fit.pca_holdout_mm:.2f} mm)"
            if fit.holdout_mm is not None
            else ""
        )
        print(
            f"decoder: {config.code_size}-number code, {fit.steps} steps; per-vertex RMS error "
            f"train {fit.train_mm:.2f} mm{held_text}"
        )
    return autoencoder, record
