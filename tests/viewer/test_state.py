"""ViewerState without a browser: the mesh of (seed, r), uploads, exports, the reproducing
command and the plane grid."""

from __future__ import annotations

import io
import json
import shlex

import numpy as np
import pytest
import torch
import trimesh

from rank3dgan.cli import main
from rank3dgan.geometry.mesh import MeshError
from rank3dgan.viewer import ViewerError, ViewerState, load_viewer_model


@pytest.fixture
def state(viewer_model):
    return ViewerState(viewer_model, seed=3)


def loads(data: bytes, fmt: str) -> np.ndarray:
    mesh = trimesh.load(io.BytesIO(data), file_type=fmt, process=False, force="mesh")
    return np.asarray(mesh.vertices, np.float32)


def test_mesh_is_g_of_seed_and_r(state, viewer_model):
    state.set_r({"weight": 0.25, "height": -0.5})
    z = viewer_model.model.sample_latents(1, seed=3)
    expected = viewer_model.meshes(z, torch.tensor([[0.25, -0.5]]))[0]
    assert np.array_equal(state.verts, expected)
    assert (
        state.verts.shape == viewer_model.model.template_verts.shape
        and state.verts.dtype == np.float32
    )


def test_updates_bump_revision_and_skip_no_ops(state):
    first, digest = state.revision, state.digest
    state.set_attribute("weight", 0.0)  # unchanged: no recomputation
    assert state.revision == first
    state.set_attribute("weight", 0.4)
    assert state.revision == first + 1 and state.digest != digest
    assert state.timing.generate_ms > 0 and state.timing.total_ms >= state.timing.generate_ms
    state.set_attribute("weight", 0.0)
    assert state.digest == digest  # the same (seed, r) gives the same mesh


def test_seed_changes_z_and_keeps_r(state):
    state.set_attribute("height", 0.3)
    before = state.verts.copy()
    state.set_seed(4)
    assert state.r.tolist() == [0.0, 0.3] and not np.array_equal(before, state.verts)
    seed = state.random_seed(np.random.default_rng(0))
    assert state.seed == seed != 4


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: s.set_attribute("weight", 1.5), "outside"),
        (lambda s: s.set_attribute("age", 0.1), "unknown attribute 'age'.*weight, height"),
        (lambda s: s.set_r([0.1]), "needs 2 values"),
        (lambda s: s.set_r({"height": -2}), "outside"),
        (lambda s: s.set_seed(-1), "seed must be an integer"),
        (lambda s: s.set_seed("7"), "seed must be an integer"),
        (lambda s: s.export("stl"), "unknown mesh format"),
    ],
)
def test_bad_requests_are_refused_and_change_nothing(state, call, match):
    revision, r = state.revision, state.r.copy()
    with pytest.raises(ValueError, match=match):
        call(state)
    assert state.revision == revision and np.array_equal(state.r, r)


@pytest.mark.parametrize("fmt", ["obj", "glb", "ply"])
def test_export_loads_back_identical(state, fmt):
    state.set_r([0.5, -0.25])
    name, data = state.export(fmt)
    assert name == f"view-seed3-weight+0.500-height-0.250.{fmt}"
    assert np.array_equal(loads(data, fmt), state.verts)


def test_generate_command_reproduces_the_mesh_bit_for_bit(state, tmp_path, capsys):
    state.set_r([0.37, -0.81])
    command = state.generate_command(out=str(tmp_path / "out"))
    assert "--seed 3 --r weight=0.37 --r height=-0.81" in command
    argv = shlex.split(command)
    assert argv[:2] == ["rank3dgan", "generate"]
    assert main(argv[1:]) == 0
    capsys.readouterr()
    (mesh,) = (tmp_path / "out").glob("*.obj")
    assert np.array_equal(loads(mesh.read_bytes(), "obj"), state.verts)


def test_upload_encodes_to_the_sliders(state, viewer_model, viewer_dataset):
    verts = np.array(viewer_dataset.verts[0], np.float32)
    data = trimesh.Trimesh(verts, state.faces, process=False).export(file_type="obj")
    raw = state.load_mesh(data.encode(), "subject.obj")
    # The upload went through OBJ text (about 1e-7 m), which the encoder's refinement may
    # amplify: encode the vertices the viewer read, the same to the bit.
    uploaded = loads(data.encode(), "obj")
    z, r = viewer_model.model.encode(torch.from_numpy(np.asarray(uploaded, np.float32))[None])
    assert np.allclose(raw, r[0].numpy(), atol=1e-6)
    assert np.array_equal(state.r, np.clip(raw, -1, 1))
    assert state.seed is None and state.source == "subject.obj"
    assert state.generate_command() is None and "z encoded from subject.obj" in state.describe()
    expected = viewer_model.meshes(z, torch.tensor(state.r, dtype=torch.float32)[None])[0]
    assert np.allclose(state.verts, expected, atol=1e-6)
    state.set_attribute("weight", 1.0)  # then edited live
    assert state.r[0] == 1.0 and state.source == "subject.obj"


def test_latents_rebuild_an_edited_upload_bit_for_bit(state, viewer_dataset, tmp_path, capsys):
    verts = np.asarray(viewer_dataset.verts[1], np.float32)
    data = trimesh.Trimesh(verts, state.faces, process=False).export(file_type="glb")
    state.load_mesh(data, "b.glb")
    state.set_r([-0.2, 0.9])
    name, payload = state.latents()
    record = json.loads(payload)
    assert name == "latents.json" and record["command"] == "view" and record["input"] == "b.glb"
    (tmp_path / name).write_bytes(payload)
    command = state.latents_command(str(tmp_path / name), str(tmp_path / "again"))
    assert main(shlex.split(command)[1:]) == 0
    capsys.readouterr()
    (mesh,) = (tmp_path / "again").glob("*.obj")
    assert np.array_equal(loads(mesh.read_bytes(), "obj"), state.verts)


def test_seed_latents_record_the_seed(state):
    record = json.loads(state.latents()[1])
    assert record["z_seed"] == 3 and record["meshes"][0]["r_named"] == {"weight": 0, "height": 0}


SPHERE = trimesh.creation.icosphere(2)


def _obj(verts: np.ndarray, faces: np.ndarray) -> bytes:
    return trimesh.Trimesh(verts, faces, process=False).export(file_type="obj").encode()


@pytest.mark.parametrize(
    "make, filename, units, match",
    [
        (lambda v, f: b"this is not a mesh", "junk.obj", "m", "junk.obj"),
        (lambda v, f: b"", "empty.obj", "m", "empty"),
        (lambda v, f: _obj(v, f), "body.stl", "m", "unsupported mesh format '.stl'"),
        (lambda v, f: _obj(SPHERE.vertices, SPHERE.faces), "ball.obj", "m", "ball.obj: has 162 v"),
        (lambda v, f: _obj(v * 100, f), "cm.obj", "m", "looks like centimetres"),
        (lambda v, f: _obj(v[::-1].copy(), f), "reordered.obj", "m", "not in the template.s order"),
        (lambda v, f: _obj(v, f), "body.obj", "furlongs", "unknown unit"),
    ],
)
def test_bad_uploads_are_refused_with_the_users_file_name(
    state, viewer_dataset, make, filename, units, match
):
    verts = np.asarray(viewer_dataset.verts[0], np.float64)
    revision, before = state.revision, state.verts.copy()
    with pytest.raises(MeshError, match=match) as info:
        state.load_mesh(make(verts, state.faces), filename, units)
    assert "rank3dgan-view-" not in str(info.value)  # not the temporary copy's path
    assert state.revision == revision and np.array_equal(state.verts, before)
    assert state.seed == 3 and state.source is None


def test_upload_in_centimetres_with_units(state, viewer_dataset):
    verts = np.asarray(viewer_dataset.verts[0], np.float64)
    state.load_mesh(_obj(verts * 100, state.faces), "cm.obj", "cm")
    assert np.allclose(state.input_verts, verts, atol=1e-6)


def test_plane_grid_image(state):
    image = state.plane_grid(steps=3, size=48)
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.shape[1] == 3 * 48 + 2  # three cells of one view and two separators
    assert (image < 200).any()  # meshes drawn


def test_bad_checkpoints_are_refused_clearly(viewer_checkpoint, tmp_path):
    with pytest.raises(ValueError, match="no checkpoint there"):
        load_viewer_model(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="unreadable checkpoint"):
        load_viewer_model(junk)
    state = torch.load(viewer_checkpoint, weights_only=True)
    state["generator_ema"].pop(next(iter(state["generator_ema"])))
    broken = tmp_path / "broken.pt"
    torch.save(state, broken)
    with pytest.raises(ViewerError, match="broken.pt: cannot rebuild the model"):
        load_viewer_model(broken)
