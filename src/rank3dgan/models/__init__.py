"""Networks on multi-chart tensors: periodic layers, projection, landmark layer, G, D, E."""

from rank3dgan.models.build import Models, build_models
from rank3dgan.models.config import (
    CriticConfig,
    GeneratorConfig,
    ModelConfig,
    model_config,
)
from rank3dgan.models.critic import Critic, CriticBody, CriticOutput, Encoder
from rank3dgan.models.generator import Generator, GeneratorOutput
from rank3dgan.models.landmarks import (
    LandmarkConsistency,
    LandmarkStructure,
    landmark_consensus,
    solve_scale_translation,
    triplet_landmark_pixels,
)
from rank3dgan.models.layers import (
    PeriodicUpsample2x,
    circular_conv,
    count_parameters,
    periodic_upsample2x,
    reference_init_,
)
from rank3dgan.models.projection import SymmetryProjection

__all__ = [
    "Critic",
    "CriticBody",
    "CriticConfig",
    "CriticOutput",
    "Encoder",
    "Generator",
    "GeneratorConfig",
    "GeneratorOutput",
    "LandmarkConsistency",
    "LandmarkStructure",
    "ModelConfig",
    "Models",
    "PeriodicUpsample2x",
    "SymmetryProjection",
    "build_models",
    "circular_conv",
    "count_parameters",
    "landmark_consensus",
    "model_config",
    "periodic_upsample2x",
    "reference_init_",
    "solve_scale_translation",
    "triplet_landmark_pixels",
]
