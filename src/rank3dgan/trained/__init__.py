"""The trained model: the checkpoint format and the facade every user-facing part consumes.

Generation, editing, the viewer and evaluation load a checkpoint with :func:`load_checkpoint`
and use the :class:`TrainedModel` without importing the training loop; training writes the
checkpoints (:func:`save_checkpoint`) and rebuilds its networks with :func:`build_networks`.
The configuration a checkpoint stores (:class:`TrainConfig`) and the slider map it applies
(:class:`SliderCalibration`) live here too.
"""

from rank3dgan.trained.calibration import SliderCalibration
from rank3dgan.trained.checkpoint import LAST, export_model, read_checkpoint, save_checkpoint
from rank3dgan.trained.config import (
    TrainConfig,
    TrainingError,
    config_from_dict,
    config_to_dict,
    model_config_from_dict,
)
from rank3dgan.trained.model import TrainedModel, build_networks, load_checkpoint

__all__ = [
    "LAST",
    "SliderCalibration",
    "TrainConfig",
    "TrainedModel",
    "TrainingError",
    "build_networks",
    "config_from_dict",
    "config_to_dict",
    "export_model",
    "load_checkpoint",
    "model_config_from_dict",
    "read_checkpoint",
    "save_checkpoint",
]
