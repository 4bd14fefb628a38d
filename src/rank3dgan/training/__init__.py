"""Training: configs and presets, losses, the loop, checkpoints and the trained model."""

from rank3dgan.training.checkpoint import TrainedModel, load_checkpoint, read_checkpoint
from rank3dgan.training.config import (
    TRAIN_PRESETS,
    TrainConfig,
    TrainingError,
    apply_overrides,
    get_preset,
    parse_overrides,
)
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
