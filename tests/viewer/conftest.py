"""A tiny two-attribute checkpoint (weight, height) shared by the viewer tests."""

from __future__ import annotations

import pytest

from tinymodels import tiny_checkpoint, tiny_dataset


@pytest.fixture(scope="session")
def viewer_dataset(tmp_path_factory):
    return tiny_dataset(tmp_path_factory.mktemp("viewer") / "data")


@pytest.fixture(scope="session")
def viewer_checkpoint(viewer_dataset, tmp_path_factory):
    return tiny_checkpoint(viewer_dataset.path, tmp_path_factory.mktemp("viewer") / "run")


@pytest.fixture(scope="session")
def viewer_model(viewer_checkpoint):
    from rank3dgan.viewer import load_viewer_model

    return load_viewer_model(viewer_checkpoint)
