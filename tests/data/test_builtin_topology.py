"""Folders of meshes with a built-in template's topology need no structure file (anny-body-lite
OBJs written here; the first anny build takes about a minute)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from rank3dgan.cli import main
from rank3dgan.data.anny_body import PHENOTYPES
from rank3dgan.data.builtin_topology import (
    BUILTIN_TOPOLOGIES,
    builtin_template,
    match_builtin_topology,
)

from .conftest import write_structure


@pytest.fixture(scope="module")
def lite_folder(tmp_path_factory, lite_source, lite_template):
    """4 anny-body-lite bodies of growing weight as OBJs, and who is heavier in pairs.csv."""
    root = tmp_path_factory.mktemp("lite") / "meshes"
    root.mkdir()
    params = np.tile([0.5, 0.8, 0.5, 0.5, 0.5, 0.5], (4, 1))  # (4, 6) adults
    params[:, PHENOTYPES.index("weight")] = np.linspace(0.1, 0.9, 4)
    verts = lite_source.vertices(params)  # (4, 1155, 3)
    for k, v in enumerate(verts):
        trimesh.Trimesh(v, lite_template.faces, process=False).export(root / f"body{k}.obj")
    rows = ["more,less,attribute", "body1,body0,weight", "body3,body2,weight", "body2,body0,weight"]
    (root / "pairs.csv").write_text("\n".join(rows) + "\n")
    return root


def test_the_topology_table_matches_the_templates(lite_template, body_template, face_template):
    templates = {"anny-body-lite": lite_template, "anny-body": body_template}
    templates["anny-face"] = face_template
    for name, (n_verts, n_faces) in BUILTIN_TOPOLOGIES.items():
        t = templates[name]
        assert (len(t.verts), len(t.faces)) == (n_verts, n_faces), name
        assert match_builtin_topology(n_verts, t.faces) == name
        assert builtin_template(name).structure == t.structure
    shuffled = lite_template.faces[::-1]  # same counts, other faces: no match
    assert match_builtin_topology(len(lite_template.verts), shuffled) is None


def test_a_folder_of_lite_bodies_uses_the_lite_structure(
    lite_folder, lite_template, tmp_path, capsys
):
    assert not (lite_folder / "structure.json").exists()
    code = main(["prepare", "--source", "folder", "--path", str(lite_folder), "--holdout", "0",
                 "--quiet", "--out", str(tmp_path / "ds")])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    line = (
        f"rank3dgan: warning: {lite_folder / 'structure.json'} is missing; using the"
        " anny-body-lite structure: the meshes share its topology (1155 vertices, 2306 faces)"
    )
    assert line in err.splitlines() and err.count("warning") == 1
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert meta["structure"] == lite_template.structure.to_json()
    assert meta["part_names"] == list(lite_template.part_names)
    assert meta["chart_size"] == lite_template.chart_size
    part_labels = np.load(tmp_path / "ds" / "labels.npy")
    np.testing.assert_array_equal(part_labels, lite_template.part_labels)
    assert meta["counts"]["pairs"] == 3


def test_a_structure_file_wins_over_the_built_in_one(lite_folder, tmp_path):
    from rank3dgan.data import get_source

    own = tmp_path / "meshes"
    own.mkdir()
    for p in lite_folder.iterdir():
        (own / p.name).write_bytes(p.read_bytes())
    write_structure(own / "structure.json")
    template = get_source("folder", path=str(own)).template()
    assert template.structure.landmark_names == ("a", "b", "c", "d")
    assert template.part_names == ("surface",)
