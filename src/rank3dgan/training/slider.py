"""The slider of a trained model, fitted after the GAN phase or refitted on a checkpoint:
the attribute scorer of the real data and the calibration of the user's r onto the real data's
quantiles as the scorer measures them.

``rank3dgan calibrate CKPT --data DIR --out NEW.pt`` refits both on a trained checkpoint
without training anything (:func:`recalibrate`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from rank3dgan.data.pairs import TRAIN
from rank3dgan.models.basis import LinearBasis
from rank3dgan.trained.calibration import SliderCalibration
from rank3dgan.trained.config import TrainingError
from rank3dgan.trained.scorer import AttributeScorer, fit_scorer
from rank3dgan.training.calibration import fit_quantile_calibration
from rank3dgan.training.recentre import fit_offset


def dataset_scorer(dataset, attributes: tuple[str, ...]) -> AttributeScorer:
    """The scorer of ``attributes`` fitted on a dataset's training meshes and training pairs.

    Raises:
        TrainingError: an attribute the dataset does not have, or whose pairs compare nothing.
    """
    names = list(dataset.attribute_names)
    missing = [a for a in attributes if a not in names]
    if missing:
        raise TrainingError(f"{dataset.path}: no attribute {missing} (it has {names})")
    train = np.flatnonzero(dataset.mesh_split == TRAIN)
    row = -np.ones(len(dataset.mesh_split), dtype=np.int64)
    row[train] = np.arange(len(train))
    p = dataset.pairs
    i, j = row[p.i], row[p.j]
    keep = (p.split == TRAIN) & (i >= 0) & (j >= 0)
    labels = p.labels[keep][:, [names.index(a) for a in attributes]]
    verts = torch.from_numpy(np.array(dataset.verts[train], dtype=np.float32))
    try:
        return fit_scorer(verts, i[keep], j[keep], labels, tuple(attributes))
    except ValueError as exc:
        raise TrainingError(f"{dataset.path}: {exc}") from None


@torch.no_grad()
def fit_slider(
    config,
    dataset,
    attributes: tuple[str, ...],
    latent_dim: int,
    meshes: Callable[[Tensor, Tensor], Tensor],
    device: torch.device | str,
) -> tuple[SliderCalibration, dict, AttributeScorer]:
    """Scorer and quantile-scale calibration of a trained G.

    Args:
        config: the run's TrainConfig (``calibration_codes``, seed).
        dataset: its dataset.
        attributes: the ranked attributes, in r's order.
        latent_dim: z's dimension.
        meshes: (z, G's r) -> meshes (B, V, 3) of G.
        device: where z lives.

    Returns:
        The calibration, its JSON-able record, and the scorer (encode, edit and transfer use
        it).
    """
    scorer = dataset_scorer(dataset, attributes).to(device)
    cal, record = fit_quantile_calibration(
        meshes, scorer, latent_dim, device, count=config.calibration_codes, seed=config.seed
    )
    return cal, record, scorer


def recalibrate(
    checkpoint: str | os.PathLike, data_dir: str | os.PathLike, out: str | os.PathLike,
    overwrite: bool = False, codes: int | None = None, recentre: bool | None = None,
) -> dict:  # fmt: skip
    """Refit the scorer and the slider calibration of a trained checkpoint on its dataset.

    Args:
        checkpoint: a training or exported checkpoint.
        data_dir: the dataset it was trained on (same template).
        out: the new checkpoint (written atomically; the input is left as it is).
        overwrite: replace an existing ``out``.
        codes: latent codes whose median score the calibration traces at each r (None: the
            checkpoint's ``calibration_codes``). The median of the score's real quantile is
            steep near the slider's ends, where real meshes are few, so more codes place the
            ends more precisely; the choice is stored in the new checkpoint's config.
        recentre: refit G's mean offset (:mod:`rank3dgan.training.recentre`) before the
            calibration and store it (False: drop a stored one; None: as the checkpoint's
            ``recentre``). Basis output only.

    Returns:
        The calibration record, with ``"out"``.

    Raises:
        TrainingError: unreadable checkpoint, a dataset on another template or without the
            model's attributes, an existing ``out`` without ``overwrite``.
    """
    import dataclasses

    from rank3dgan.data import load_dataset
    from rank3dgan.trained.checkpoint import open_checkpoint, read_checkpoint, save_checkpoint
    from rank3dgan.trained.config import config_from_dict, config_to_dict
    from rank3dgan.trained.model import load_checkpoint

    out = Path(out)
    if out.exists() and not overwrite:
        raise TrainingError(f"{out} exists; choose another --out or pass --overwrite")
    if codes is not None and codes < 1:
        raise TrainingError(f"codes must be >= 1, got {codes}")
    opened = open_checkpoint(checkpoint)  # one read for the state and the model
    state = read_checkpoint(opened)
    model = load_checkpoint(opened, calibrated=False)
    dataset = load_dataset(data_dir)
    if dataset.verts.shape[1:] != model.template_verts.shape or not np.array_equal(
        np.asarray(dataset.faces), model.faces
    ):
        raise TrainingError(
            f"{dataset.path}: its meshes are not on the checkpoint's template "
            f"({dataset.verts.shape[1]} vs {len(model.template_verts)} vertices); give the "
            "dataset the model was trained on"
        )
    config = dataclasses.replace(
        model.config, calibrate=True,
        calibration_codes=model.config.calibration_codes if codes is None else codes,
        recentre=model.config.recentre if recentre is None else recentre,
    )  # fmt: skip
    attributes = model.attribute_names
    if not attributes:
        raise TrainingError(f"{checkpoint}: an unconditional model has no slider to calibrate")
    if config.recentre and state.get("basis") is None:
        raise TrainingError(
            f"{checkpoint}: recentre needs a basis generator (generator_output basis:K); this "
            "one makes charts"
        )
    train_verts = torch.from_numpy(np.array(dataset.verts[dataset.mesh_split == TRAIN], np.float32))
    state["coefficient_offset"] = state["coefficient_offset_record"] = None
    model.generator.coefficient_offset.zero_()
    if config.recentre:
        basis = LinearBasis.from_state(state["basis"])
        real_c = basis.coefficients(train_verts).to(model.device)
        offset, offset_record = fit_offset(
            model.generator, real_c, len(attributes), seed=config.seed
        )
        model.generator.coefficient_offset.copy_(offset)
        state.update(coefficient_offset=offset.cpu(), coefficient_offset_record=offset_record)

    cal, record, scorer = fit_slider(
        config, dataset, attributes, model.latent_dim, model.generator_meshes, model.device
    )
    state["config"] = config_to_dict(config)
    if isinstance(state.get("resolved"), dict):
        state["resolved"]["config"] = state["config"]
    config_from_dict(state["config"])  # the stored form reads back
    state.update(calibration=cal.state(), calibration_record=record, scorer=scorer.state())
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(state, out)
    return {**record, "coefficient_offset": state["coefficient_offset_record"], "out": str(out)}
