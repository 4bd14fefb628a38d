"""Shared fixtures of the labelling tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def label_data(build_once):
    """A 40-mesh anny-body-lite dataset directory ranking weight, built once per run."""
    from rank3dgan.data import prepare_dataset

    def make(folder):
        prepare_dataset(
            "anny-body-lite", folder / "data", n_meshes=40, n_pairs=20, attributes=("weight",),
            seed=0,
        )  # fmt: skip

    return build_once("label-data", make) / "data"
