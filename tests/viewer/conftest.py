"""A tiny two-attribute checkpoint (weight, height) shared by the viewer tests: `tiny_run`,
the one the apps tests read too."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def viewer_dataset(tiny_run):
    from rank3dgan.data import load_dataset

    return load_dataset(tiny_run / "data")


@pytest.fixture(scope="session")
def viewer_checkpoint(tiny_run):
    return tiny_run / "run" / "checkpoint-last.pt"


@pytest.fixture(scope="session")
def viewer_model(viewer_checkpoint):
    from rank3dgan.viewer import load_viewer_model

    return load_viewer_model(viewer_checkpoint)
