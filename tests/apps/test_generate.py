"""generate on a tiny freshly trained checkpoint: sweeps, planes, samples, exports that load
back identical, and latents.json that regenerates the meshes bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from rank3dgan.apps.generate import generate, regenerate_to
from rank3dgan.apps.latents import _CACHE, file_sha256, latents_tensors, read_latents, regenerate
from rank3dgan.apps.meshio import read_mesh
from rank3dgan.cli import main as cli_main


def _load_back(path) -> np.ndarray:
    loaded = trimesh.load(path, process=False, force="mesh")
    return np.asarray(loaded.vertices), np.asarray(loaded.faces)


@pytest.mark.parametrize("fmt", ["obj", "ply", "glb"])
def test_line_sweep_writes_meshes_that_load_back_identical(
    tiny_checkpoint, tiny_model, fmt, tmp_path
):
    out = tmp_path / "sweep"
    result = generate(
        tiny_checkpoint, out, attributes=("weight",), steps=3, seed=4, fmt=fmt, size=64
    )
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        [
            f"000-z0-weight-1.000.{fmt}",
            f"001-z0-weight+0.000.{fmt}",
            f"002-z0-weight+1.000.{fmt}",
            "grid.png",
            "latents.json",
        ]
    )
    assert [p.name for p in result.files] == names[:3]
    faces = tiny_model.model.faces
    for path, verts in zip(result.files, result.verts):
        loaded, loaded_faces = _load_back(path)
        assert loaded.shape == verts.shape
        assert np.array_equal(loaded.astype(np.float32), verts)  # exact float32 round trip
        assert np.array_equal(loaded_faces, faces)
        ours, _ = read_mesh(path)  # the loader edit / transfer use
        assert np.array_equal(ours.astype(np.float32), verts)
    record = read_latents(out / "latents.json")
    assert record["checkpoint_sha256"] == file_sha256(tiny_checkpoint)
    assert record["z_seed"] == 4 and record["attribute_names"] == ["weight", "height"]
    assert [m["r"] for m in record["meshes"]] == [[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]]
    assert {m["z_index"] for m in record["meshes"]} == {0}
    z = torch.tensor(record["z"], dtype=torch.float32)
    assert torch.equal(z, tiny_model.model.sample_latents(1, seed=4))  # the seed rebuilds z
    image = np.asarray(Image.open(out / "grid.png"))
    assert image.shape[1] == 3 * 2 * 64 + 2 and (image != 255).any()


def test_meshes_depend_only_on_their_own_z_and_r(tiny_checkpoint, tiny_model, tmp_path):
    result = generate(tiny_checkpoint, tmp_path / "a", steps=3, attributes=("weight",), size=32)
    z = tiny_model.model.sample_latents(1, seed=0)
    direct = tiny_model.model.meshes(z, torch.tensor([[1.0, 0.0]])).numpy()[0]
    assert np.array_equal(result.verts[2], direct)  # batch 1 == one G(z, r) call


def test_plane_of_two_attributes_with_several_codes(tiny_checkpoint, tmp_path):
    out = tmp_path / "plane"
    result = generate(
        tiny_checkpoint, out, attributes=("weight", "height"), steps=3, count=2, size=64
    )
    assert len(result.files) == 18 and result.verts.shape[0] == 18
    record = read_latents(out / "latents.json")
    r = np.array([m["r"] for m in record["meshes"]])
    values = [-1.0, 0.0, 1.0]
    expected = [(a, b) for _ in range(2) for b in values for a in values]
    assert [tuple(x) for x in r] == expected
    assert [m["z_index"] for m in record["meshes"]] == [0] * 9 + [1] * 9
    assert result.files[5].name == "005-z0-weight+1.000-height+0.000.obj"
    assert record["grid"]["rows"] == 6 and record["grid"]["cols"] == 3
    assert record["grid"]["labels"][5] == "#0 weight=+1.00 height=+0.00"
    image = Image.open(out / "grid.png")
    assert image.size == (3 * 128 + 2, 6 * (10 + 6 + 64) + 5)


def test_fixed_and_random_values_and_samples(tiny_checkpoint, tmp_path):
    fixed = generate(
        tiny_checkpoint, tmp_path / "f", attributes=("weight",), steps=2, fixed=["height=0.8"]
    )
    rec = read_latents(fixed.latents)
    assert [m["r_named"]["height"] for m in rec["meshes"]] == [np.float32(0.8).item()] * 2
    samples = generate(tiny_checkpoint, tmp_path / "s", count=5, random_r=True, seed=3, size=32)
    rec = read_latents(samples.latents)
    r = np.array([m["r"] for m in rec["meshes"]])
    assert r.shape == (5, 2) and (np.abs(r) <= 1).all() and len(np.unique(r)) == 10
    assert len({tuple(z) for z in rec["z"]}) == 5
    assert samples.files[0].name.startswith("000-z0-weight")  # unswept: all r in the name
    zero = generate(tiny_checkpoint, tmp_path / "zero", count=2, fixed={"weight": -0.5}, size=32)
    assert [m["r"] for m in read_latents(zero.latents)["meshes"]] == [[-0.5, 0.0]] * 2


def test_latents_regenerate_the_same_meshes_bit_for_bit(tiny_checkpoint, tmp_path, capsys):
    first = generate(
        tiny_checkpoint,
        tmp_path / "first",
        attributes=("weight", "height"),
        steps=2,
        count=2,
        seed=11,
        fmt="ply",
        size=64,
    )
    _CACHE.clear()  # a freshly loaded checkpoint, as in a new process
    _, record, meshes = regenerate(first.latents)
    assert np.array_equal(np.stack([v for v, _ in meshes]), first.verts)
    z, r = latents_tensors(record, 8)
    assert z.shape == (8, 8) and r.shape == (8, 2)
    again = regenerate_to(first.latents, tmp_path / "again", size=64)
    for a, b in zip(first.files, again.files):
        assert a.name == b.name and a.read_bytes() == b.read_bytes()
    assert (tmp_path / "again" / "grid.png").read_bytes() == first.grid.read_bytes()
    # The CLI path, from another folder, in another format.
    code = cli_main(
        [
            "generate",
            "--latents",
            str(first.latents),
            "--out",
            str(tmp_path / "cli"),
            "--format",
            "obj",
            "--size",
            "32",
        ]
    )
    assert code == 0 and "wrote 8 meshes" in capsys.readouterr().out
    for a in first.files:
        back, _ = read_mesh(tmp_path / "cli" / (a.stem + ".obj"))
        ply, _ = read_mesh(a)
        assert np.array_equal(back.astype(np.float32), ply.astype(np.float32))
    assert json.loads((tmp_path / "cli" / "latents.json").read_text())["mesh_format"] == "obj"


def test_overwrite_replaces_a_folder_atomically(tiny_checkpoint, tmp_path):
    out = tmp_path / "o"
    generate(tiny_checkpoint, out, attributes=("weight",), steps=3, size=32)
    with pytest.raises(FileExistsError, match="--overwrite"):
        generate(tiny_checkpoint, out, attributes=("weight",), steps=2)
    assert len(list(out.glob("*.obj"))) == 3
    generate(tiny_checkpoint, out, attributes=("weight",), steps=2, overwrite=True, size=32)
    assert len(list(out.glob("*.obj"))) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no staging folders left
