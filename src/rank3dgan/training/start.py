"""Fit G's latent start (``latent_start``) on the training meshes before the GAN."""

from __future__ import annotations

import torch

from rank3dgan.models.basis import LinearBasis
from rank3dgan.models.latent_start import LatentStart
from rank3dgan.trained.config import TrainConfig, TrainingError
from rank3dgan.trained.scorer import AttributeScorer
from rank3dgan.training.data import ChartData


def fit_latent_start(
    config: TrainConfig,
    basis: LinearBasis,
    data: ChartData,
    attributes: tuple[str, ...] = (),
    scorer: AttributeScorer | None = None,
) -> LatentStart | None:
    """The start fitted to the training meshes' leading whitened coefficients; None with
    ``latent_start=none``.

    ``attributes``: the run's ranked attributes, whose real scores the ``conditional`` start
    regresses on, read by ``scorer`` (the run's dataset scorer; fitted
    here when None).

    Every process fits the same start (same data, same seed), so no broadcast is needed.

    Raises:
        TrainingError: too few training meshes for the start.
    """
    if config.latent_start == "none" or basis is None:
        return None
    with torch.no_grad():
        values = basis.coefficients(data.verts[data.train_meshes].cpu())  # (N, K)
    m = min(config.latent_dim, values.shape[1])
    start = LatentStart(config.latent_start, m, len(attributes))
    scores = None
    if start.kind == "conditional" and attributes:
        if scorer is None:
            from rank3dgan.training.slider import dataset_scorer

            scorer = dataset_scorer(data.dataset, tuple(attributes))
        scores = scorer.score(data.verts[data.train_meshes].cpu())  # (N, A)
    try:
        return start.fit(values[:, :m], seed=config.seed, scores=scores)
    except ValueError as exc:
        raise TrainingError(f"{data.dataset.path}: {exc}") from None
