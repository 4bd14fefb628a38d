"""Training: presets, the loop, the encoder phase, slider calibration fitting, data parallel.

The checkpoint format and the trained model are in :mod:`rank3dgan.trained`, the losses in
:mod:`rank3dgan.models.losses`; the names below stay importable from here.
"""

from rank3dgan.trained import (
    TrainConfig,
    TrainedModel,
    TrainingError,
    load_checkpoint,
    read_checkpoint,
)
from rank3dgan.trained.config import apply_overrides
from rank3dgan.training.config import TRAIN_PRESETS, get_preset, parse_overrides
from rank3dgan.training.loop import train

__all__ = [
    "TRAIN_PRESETS",
    "TrainConfig",
    "TrainedModel",
    "TrainingError",
    "apply_overrides",
    "get_preset",
    "load_checkpoint",
    "parse_overrides",
    "read_checkpoint",
    "train",
]
