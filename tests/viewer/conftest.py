"""A tiny two-attribute checkpoint (weight, height) shared by the viewer tests."""

from __future__ import annotations

import pytest
import torch

from tinymodels import tiny_checkpoint, tiny_dataset


@pytest.fixture(scope="session", autouse=True)
def one_thread():
    """Tiny models run faster on one thread on a busy 2-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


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
