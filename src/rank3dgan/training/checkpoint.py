"""Checkpoints and the trained model: moved to :mod:`rank3dgan.trained` (re-exported here).

The trained model is what every user-facing part consumes, so it lives below the training loop;
this module keeps the ``rank3dgan.training.checkpoint`` imports working.
"""

from rank3dgan.trained.checkpoint import (
    FORMAT,
    LAST,
    OPTIONAL_KEYS,
    SHIPPED_KEYS,
    VERSION,
    export_model,
    read_checkpoint,
    save_checkpoint,
)
from rank3dgan.trained.model import TrainedModel, build_networks, load_checkpoint

__all__ = [
    "FORMAT",
    "LAST",
    "OPTIONAL_KEYS",
    "SHIPPED_KEYS",
    "VERSION",
    "TrainedModel",
    "build_networks",
    "export_model",
    "load_checkpoint",
    "read_checkpoint",
    "save_checkpoint",
]
