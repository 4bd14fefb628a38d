"""A tiny freshly trained checkpoint (two attributes, a few thousand parameters, ~5 s) shared
by the generate / edit / transfer tests: `tiny_run`, built once per run for these and the
viewer tests."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def tiny_dataset(tiny_run):
    from rank3dgan.data import load_dataset

    return load_dataset(tiny_run / "data")


@pytest.fixture(scope="session")
def tiny_checkpoint(tiny_run):
    """RUN/checkpoint-last.pt of cpu-body shrunk to 3 steps, ranking weight and height."""
    return tiny_run / "run" / "checkpoint-last.pt"


@pytest.fixture(scope="session")
def tiny_model(tiny_checkpoint):
    from rank3dgan.apps.latents import load_model

    return load_model(tiny_checkpoint)


@pytest.fixture(scope="session")
def real_meshes(tiny_dataset, tiny_model, tmp_path_factory):
    """Two dataset meshes (a light and a heavy body) written as OBJ in metres."""
    from rank3dgan.apps.meshio import write_mesh

    folder = tmp_path_factory.mktemp("inputs")
    weight = np.asarray(tiny_dataset.attributes)[:, 0]
    paths = []
    for name, index in (("light", int(np.argmin(weight))), ("heavy", int(np.argmax(weight)))):
        verts = np.asarray(tiny_dataset.verts[index])
        paths.append(write_mesh(verts, tiny_model.model.faces, folder / f"{name}.obj"))
    return paths
