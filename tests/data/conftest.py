"""Shared fixtures for the data tests.

anny fixtures are session-scoped: the first anny build (empty cache) takes ~1-1.5 min once,
afterwards loading a model takes < 2 s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest


@pytest.fixture(scope="session")
def lite_source():
    from rank3dgan.data.anny_sources import AnnyBodySource

    return AnnyBodySource(lite=True)


@pytest.fixture(scope="session")
def lite_template(lite_source):
    return lite_source.template()


@pytest.fixture(scope="session")
def body_template():
    from rank3dgan.data.anny_sources import AnnyBodySource

    return AnnyBodySource(lite=False).template()


@pytest.fixture(scope="session")
def face_source():
    from rank3dgan.data.anny_sources import AnnyFaceSource

    return AnnyFaceSource()


@pytest.fixture(scope="session")
def face_template(face_source):
    return face_source.template()


@pytest.fixture(scope="session")
def lite_dataset(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("ds") / "lite"
    return prepare_dataset(
        "anny-body-lite", out, n_meshes=400, n_pairs=300, attributes=("weight", "height"),
        holdout=0.2, label_noise=0.1, seed=3,
    )  # fmt: skip


def tetra_sphere(n_sub: int = 1):
    """A small closed genus-0 triangle mesh (icosphere)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=n_sub)
    return np.asarray(m.vertices), np.asarray(m.faces, np.int64)


def write_pca_npz(path, n_comp: int = 4, seed: int = 0, **overrides):
    """A tiny linear model on an icosphere, with a two-triplet structure."""
    verts, faces = tetra_sphere(1)
    rng = np.random.default_rng(seed)
    arrays = {
        "mean": verts.reshape(-1),
        "basis": rng.normal(size=(n_comp, len(verts), 3)) * 0.01,
        "std": np.linspace(2.0, 0.5, n_comp),
        "faces": faces,
        "landmarks": np.array([0, 5, 9, 20]),
        "triplets": np.array([[0, 1, 2], [1, 2, 3]]),
    }
    arrays.update(overrides)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)
    return path


def write_structure(path, landmarks=None, triplets=None):
    lm = landmarks or {"a": 0, "b": 5, "c": 9, "d": 20}
    tr = triplets or [["a", "b", "c"], ["b", "c", "d"]]
    path.write_text(json.dumps({"landmarks": lm, "triplets": tr}))
    return path
