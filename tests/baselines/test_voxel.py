"""The voxel baseline's networks and settings."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from rank3dgan.baselines.common import BaselineError
from rank3dgan.baselines.voxel import (
    PRESETS,
    VoxelCritic,
    VoxelGenerator,
    train_voxel,
    voxel_config,
)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_presets_build_networks_of_their_resolution(preset):
    config = PRESETS[preset]
    widths = tuple(w // 8 for w in config.widths)  # the shapes, not the sizes, are tested
    G = VoxelGenerator(config.latent_dim, 2, widths)
    D = VoxelCritic(2, widths)
    occ = G(torch.randn(2, config.latent_dim), torch.rand(2, 2) * 2 - 1)
    res = config.resolution
    assert occ.shape == (2, 1, res, res, res)
    assert float(occ.min()) >= 0 and float(occ.max()) <= 1
    score, rank = D(occ)
    assert score.shape == (2,) and rank.shape == (2, 2)


def test_config_refuses_widths_that_miss_the_resolution():
    with pytest.raises(BaselineError, match="log2"):
        voxel_config({"resolution": 32, "widths": [64, 32]})
    with pytest.raises(BaselineError, match="unknown voxel setting"):
        voxel_config({"resolutoin": 32})
    assert voxel_config({"resolution": 16, "widths": [8, 4]}).widths == (8, 4)


def test_open_meshes_are_refused():
    faces = SimpleNamespace(structure=SimpleNamespace(kind="disk"), path="face-data")
    with pytest.raises(BaselineError, match="open"):
        train_voxel(faces, PRESETS["cpu-voxel"])
