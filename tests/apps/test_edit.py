"""edit and transfer on a tiny freshly trained checkpoint, and the input-mesh checks
(vertex correspondence, units, frame)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.apps.edit import edit, transfer
from rank3dgan.apps.latents import read_latents, regenerate
from rank3dgan.apps.meshio import check_correspondence, read_mesh, write_mesh
from rank3dgan.geometry.mesh import MeshError


def _encode(model, path):
    verts, _ = read_mesh(path)
    return model.model.encode(torch.from_numpy(verts.astype(np.float32))[None])


def test_edit_writes_reconstruction_and_two_sweeps(
    tiny_checkpoint, tiny_model, real_meshes, tmp_path
):
    out = tmp_path / "edit"
    result = edit(tiny_checkpoint, real_meshes[0], out, attribute="weight", steps=3, size=96)
    z, r = _encode(tiny_model, real_meshes[0])
    start = float(r[0, 0].clamp(-1, 1))
    names = sorted(p.name for p in out.iterdir())
    assert len(names) == 1 + 2 * 3 + 2 and "reconstruction.obj" in names
    record = read_latents(out / "latents.json")
    weights = [m["r_named"]["weight"] for m in record["meshes"]]
    assert weights[1] == -1.0 and weights[-1] == 1.0
    assert weights[3] == weights[4] == pytest.approx(start)  # down ends where up starts: r*
    assert all(m["r_named"]["height"] == pytest.approx(float(r[0, 1])) for m in record["meshes"])
    assert record["r_encoded"] == pytest.approx(float(r[0, 0]))
    verts_in = torch.from_numpy(read_mesh(real_meshes[0])[0].astype(np.float32))[None]
    reconstruction = tiny_model.model.reconstruct(verts_in)
    assert np.array_equal(result.verts[0], reconstruction.numpy()[0])
    back, _ = read_mesh(out / "reconstruction.obj")
    # OBJ keeps 17 decimals: exact up to 1e-17 m (x = 1e-18 on the mirror plane reads as 0).
    np.testing.assert_allclose(back.astype(np.float32), result.verts[0], rtol=0, atol=1e-16)
    assert record["grid"]["cells"][0] == "input" and record["grid"]["rows"] == 2
    _, _, again = regenerate(out / "latents.json")  # edit outputs regenerate too
    assert np.array_equal(np.stack([v for v, _ in again]), result.verts)


def test_edit_to_a_value_writes_one_mesh(tiny_checkpoint, tiny_model, real_meshes, tmp_path):
    path = tmp_path / "heavier.ply"
    result = edit(tiny_checkpoint, real_meshes[0], path, attribute="weight", to=0.8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["heavier.ply"]
    # The written mesh is G(z*, r) at the r the search applied and reported ...
    z, r = _encode(tiny_model, real_meshes[0])
    r[0, 0] = result.info["r_applied"]
    model = tiny_model.model
    expected = model.meshes(z, r).numpy()[0]
    assert np.array_equal(read_mesh(path)[0].astype(np.float32), expected)
    assert np.array_equal(result.verts[0], expected)
    # ... and its measured position is the one reported: the asked one where G reaches it,
    # else the nearest G makes (its r at the end of G's range).
    assert model.on_quantile_scale
    after = float(model.scorer.position(torch.from_numpy(expected)[None])[0, 0])
    assert after == pytest.approx(result.info["position_after"], abs=1e-5)
    g_r = float(model.calibration.to_model(torch.tensor([[result.info["r_applied"], 0.0]]))[0, 0])
    assert abs(after - 0.8) < 0.05 or abs(g_r) > 0.999, (after, g_r)
    folder = edit(
        tiny_checkpoint, real_meshes[0], tmp_path / "dir", attribute="height", to=-0.2, size=64
    )
    assert sorted(p.name for p in folder.out.iterdir()) == [
        "edited-height-0.200.obj",
        "grid.png",
        "latents.json",
    ]


def test_transfer_applies_the_reference_value_to_the_target(
    tiny_checkpoint, tiny_model, real_meshes, tmp_path
):
    light, heavy = real_meshes
    out = tmp_path / "light-as-heavy.glb"
    result = transfer(tiny_checkpoint, heavy, light, out, attribute="weight")
    _, r_ref = _encode(tiny_model, heavy)
    z_t, r_t = _encode(tiny_model, light)
    r_t[0, 0] = result.info["r_applied"]
    model = tiny_model.model
    expected = model.meshes(z_t, r_t).numpy()[0]
    assert np.array_equal(read_mesh(out)[0].astype(np.float32), expected)
    assert result.info["r_reference"] == pytest.approx(float(r_ref[0, 0]))
    # The output scores as the reference does, or is as far as G goes towards it.
    info = result.info
    g_r = float(model.calibration.to_model(torch.tensor([[info["r_applied"], 0.0]]))[0, 0])
    reached = abs(info["position_output"] - info["position_reference"]) < 0.05
    assert reached or abs(g_r) > 0.999, info
    assert abs(info["position_output"] - info["position_reference"]) <= abs(
        info["position_target"] - info["position_reference"]
    )
    # A GLB written by the tools is a valid input again.
    edit(tiny_checkpoint, out, tmp_path / "again.obj", attribute="weight", to=0.0)


def test_face_order_and_corner_rotation_do_not_matter(
    tiny_checkpoint, tiny_model, real_meshes, tmp_path
):
    verts, faces = read_mesh(real_meshes[0])
    shuffled = np.roll(faces[np.random.default_rng(0).permutation(len(faces))], 1, axis=1)
    path = write_mesh(verts, shuffled, tmp_path / "shuffled.obj")
    a = edit(tiny_checkpoint, path, tmp_path / "a.obj", attribute="weight", to=0.5)
    b = edit(tiny_checkpoint, real_meshes[0], tmp_path / "b.obj", attribute="weight", to=0.5)
    assert np.array_equal(a.verts, b.verts)


@pytest.fixture(scope="module")
def template(tiny_model):
    return np.asarray(tiny_model.model.template_verts), np.asarray(tiny_model.model.faces)


def test_correspondence_check_accepts_the_template_and_other_units(template):
    verts, faces = template
    assert np.array_equal(
        check_correspondence(verts, faces, verts, faces, "t"), verts.astype(np.float32)
    )
    in_cm = check_correspondence(verts * 100, faces, verts, faces, "t", units="cm")
    assert np.allclose(in_cm, verts, atol=1e-6)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda v, f: (v * 100, f), "looks like centimetres: pass --units cm"),
        (lambda v, f: (v * 1000, f), "looks like millimetres: pass --units mm"),
        (lambda v, f: (v * 0.1, f), "must be in metres"),
        (lambda v, f: (v + [0, 0, 5.0], f), "template frame"),
        (lambda v, f: (v[:-1], f[:-3]), r"template has \d+ vertices and \d+ faces"),
        (lambda v, f: (v, f[:, [0, 2, 1]][::-1].copy()[:-1]), "connect them differently"),
        (lambda v, f: (v[::-1].copy(), f), "not in the template's order"),
        (lambda v, f: (np.where(np.arange(len(v))[:, None] == 3, np.nan, v), f), "NaN"),
    ],
)
def test_correspondence_check_refuses_with_the_reason(template, change, message):
    verts, faces = change(*template)
    with pytest.raises(MeshError, match=message):
        check_correspondence(verts, faces, *template, "in.obj")


def test_transfer_and_edit_refuse_an_existing_file_without_overwrite(
    tiny_checkpoint, real_meshes, tmp_path
):
    light, heavy = real_meshes
    out = tmp_path / "taken.obj"
    out.write_text("keep me\n")
    with pytest.raises(FileExistsError, match="--overwrite"):
        transfer(tiny_checkpoint, heavy, light, out, attribute="weight")
    with pytest.raises(FileExistsError, match="--overwrite"):
        edit(tiny_checkpoint, light, out, attribute="weight", to=0.5)
    assert out.read_text() == "keep me\n"
    transfer(tiny_checkpoint, heavy, light, out, attribute="weight", overwrite=True)
    assert read_mesh(out)[0].shape[1] == 3
    edit(tiny_checkpoint, light, out, attribute="weight", to=0.5, overwrite=True)
