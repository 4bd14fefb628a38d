"""Your own meshes: a structure for a new topology (``structure propose``), the error when one is
missing, and held-out splits that keep the answers people gave. No anny model is loaded."""

from __future__ import annotations

import csv
import itertools
import json
import re
import warnings

import numpy as np
import pytest
import trimesh
from PIL import Image

from rank3dgan.charts.roundtrip import roundtrip
from rank3dgan.cli import main
from rank3dgan.data import DatasetError, DatasetWarning, prepare_dataset
from rank3dgan.data.pair_split import crossing, split_meshes_for_pairs
from rank3dgan.data.pairs import split_meshes
from rank3dgan.data.user_structure import read_structure_json
from rank3dgan.geometry.mesh import boundary_loops

from .conftest import tetra_sphere, write_structure
from testmeshes import bumpy_sphere, disk_patch

DROPPED = re.compile(r"pairs\.csv line (\d+): (\S+) more (\S+) than (\S+): crosses the train/held")


def _export(path, verts, faces):
    trimesh.Trimesh(verts, faces, process=False).export(path)
    return path


def _folder(root, n, rows, mesh=None, structure=True):
    """n meshes m00, m01, ... (a mesh scaled by 1 + k / n; file order = index) and pairs.csv."""
    verts, faces = mesh or tetra_sphere(1)
    root.mkdir()
    for k in range(n):
        _export(root / f"m{k:02d}.obj", verts * (1 + k / n), faces)
    lines = ["more,less,attribute", *(f"m{a:02d},m{b:02d},{attr}" for a, b, attr in rows)]
    (root / "pairs.csv").write_text("\n".join(lines) + "\n")
    if structure:
        write_structure(root / "structure.json")
    return root


def _random_rows(n, count, seed):
    """Distinct answers between random meshes; the larger mesh is "more size"."""
    rng = np.random.default_rng(seed)
    seen, rows = set(), []
    while len(rows) < count:
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        attr = "size" if rng.random() < 0.8 else "width"
        if (min(a, b), max(a, b), attr) not in seen:
            seen.add((min(a, b), max(a, b), attr))
            rows.append((max(a, b), min(a, b), attr))
    return rows


def _prepare(capsys, *args):
    code = main(["prepare", "--source", "folder", "--quiet", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


# ---------------------------------------------------------------------------------------------
# A missing structure


def test_missing_structure_of_an_unknown_topology_names_the_proposal_command(tmp_path, capsys):
    d = _folder(tmp_path / "meshes", 4, [(1, 0, "size")], mesh=bumpy_sphere(2), structure=False)
    with pytest.raises(DatasetError) as caught:
        prepare_dataset("folder", tmp_path / "ds", source_options={"path": str(d)})
    message = str(caught.value)
    assert str(d / "structure.json") in message and "162 vertices, 320 faces" in message
    assert f"rank3dgan structure propose {d} --out {d / 'structure.json'}" in message
    assert "docs/own-data.md" in message
    assert not (tmp_path / "ds").exists()
    code, _, err = _prepare(capsys, "--path", d, "--out", tmp_path / "ds")
    assert code == 2 and err.count("\n") == 1 and "rank3dgan structure propose" in err


# ---------------------------------------------------------------------------------------------
# structure propose


@pytest.fixture(scope="module")
def proposed(tmp_path_factory):
    """A stretched bumpy sphere and what `structure propose` wrote for it."""
    root = tmp_path_factory.mktemp("propose")
    verts, faces = bumpy_sphere(3)
    mesh = _export(root / "sphere.obj", verts, faces)
    code = main(["structure", "propose", str(mesh), "--out", str(root / "structure.json")])
    assert code == 0
    return verts, faces, root


def test_propose_writes_a_structure_whose_charts_pass_the_checks(proposed):
    verts, faces, root = proposed
    structure = read_structure_json(root / "structure.json", len(verts))
    report = roundtrip(verts, faces, structure, 32)
    assert report["flipped_triangles_all"] == 0 and report["coverage_ok"] and report["rigid"]
    assert structure.n_charts >= 2 and len(structure.landmarks) >= 8  # every --landmarks used
    # farthest-point sampling from the most extreme vertex: the first two are the two tips of
    # the long (x) axis
    tips = {int(np.argmax(verts[:, 0])), int(np.argmin(verts[:, 0]))}
    assert set(structure.landmarks[:2]) == tips
    record = json.loads((root / "structure.json").read_text())
    assert record["kind"] == "sphere" and record["num_vertices"] == len(verts)
    assert record["checks"]["flipped_triangles"] == 0 and record["checks"]["rigid"]


def test_propose_draws_every_landmark(proposed):
    _, _, root = proposed
    image = np.asarray(Image.open(root / "structure.png").convert("RGB")).astype(int)
    assert image.shape == (320, 4 * 320, 3)
    red = (image[..., 0] - image[..., 1] > 80) & (image[..., 0] > 150)
    assert red.sum() > 50  # the marker balls
    assert sorted(p.name for p in root.iterdir()) == [
        "sphere.obj",
        "structure.json",
        "structure.png",
    ]


def test_propose_then_prepare_a_folder(tmp_path, capsys):
    """The own-data page's two commands on a folder of a new topology."""
    d = _folder(
        tmp_path / "meshes", 6, _random_rows(6, 8, 0), mesh=bumpy_sphere(2), structure=False
    )
    code = main(["structure", "propose", str(d), "--out", str(d / "structure.json")])
    out = capsys.readouterr().out
    assert code == 0 and f"wrote {d / 'structure.json'}: sphere" in out and "structure.png" in out
    code, out, err = _prepare(capsys, "--path", d, "--out", tmp_path / "ds", "--holdout", 0)
    assert code == 0 and "6 meshes x 162 vertices" in out
    ds_structure = json.loads((tmp_path / "ds" / "dataset.json").read_text())["structure"]
    assert ds_structure["landmarks"] == list(
        read_structure_json(d / "structure.json", 162).landmarks
    )


def test_propose_gives_a_disk_one_boundary_quadruplet(tmp_path):
    verts, faces, _ = disk_patch(3)
    mesh = _export(tmp_path / "disk.obj", verts, faces)
    assert main(["structure", "propose", str(mesh), "--out", str(tmp_path / "s.json")]) == 0
    structure = read_structure_json(tmp_path / "s.json", len(verts))
    assert structure.kind == "disk" and structure.landmark_names == tuple(
        f"corner{k}" for k in range(4)
    )
    loop = list(boundary_loops(faces)[0])
    at = np.array([loop.index(v) for v in structure.landmarks])
    ahead = (at - at[0]) % len(loop)
    assert (np.diff(ahead) > 0).all() or (np.diff((at[0] - at) % len(loop)) > 0).all()  # in order
    gaps = np.diff(np.sort(at), append=np.sort(at)[0] + len(loop))
    assert gaps.min() >= len(loop) // 8  # spread round the boundary, not bunched
    report = roundtrip(verts, faces, structure, 32)
    assert report["flipped_triangles_all"] == 0 and report["coverage_ok"]


def _torus(path):
    m = trimesh.creation.torus(1.0, 0.3)
    return _export(path, m.vertices, m.faces)


def _two_holes(path):
    verts, faces = bumpy_sphere(2)
    z = verts[faces].mean(axis=1)[:, 2]
    keep = np.abs(z) < 0.7 * np.abs(z).max()
    sub = trimesh.Trimesh(verts, faces[keep], process=False)
    sub.remove_unreferenced_vertices()
    return _export(path, sub.vertices, sub.faces)


@pytest.mark.parametrize(
    "make, extra, message",
    [
        (_torus, [], "genus 1"),
        (_two_holes, [], "2 boundary loops"),
        (lambda p: p, [], "no such file"),
        (lambda p: _torus(p), ["--landmarks", "2"], "genus 1"),  # the mesh is checked first
    ],
)
def test_propose_refuses_bad_meshes_cleanly(tmp_path, capsys, make, extra, message):
    mesh = make(tmp_path / "bad.obj")
    code = main(["structure", "propose", str(mesh), "--out", str(tmp_path / "s.json"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not list(tmp_path.glob("s.*"))  # nothing written


def test_propose_refuses_bad_outputs_and_keeps_existing_files(proposed, tmp_path, capsys):
    _, _, root = proposed
    mesh = root / "sphere.obj"
    (tmp_path / "s.json").write_text("mine")
    cases = [
        (["--out", str(tmp_path / "s.json")], "exists; pass --overwrite"),
        (["--out", str(tmp_path / "s.txt")], "ends in .json"),
        (["--out", str(tmp_path / "no" / "s.json")], "does not exist"),
        (["--out", str(tmp_path / "t.json"), "--landmarks", "2"], "at least 3 landmarks"),
    ]
    for args, message in cases:
        assert main(["structure", "propose", str(mesh), *args]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    assert (tmp_path / "s.json").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_propose_leaves_nothing_half_written(proposed, tmp_path, monkeypatch):
    from rank3dgan.data import propose_structure

    def broken(path, record):
        raise OSError("disk full")

    monkeypatch.setattr(propose_structure, "write_structure_json", broken)
    with pytest.raises(OSError, match="disk full"):
        propose_structure.propose_structure_file(proposed[2] / "sphere.obj", tmp_path / "s.json")
    assert list(tmp_path.iterdir()) == []  # the picture went with it


# ---------------------------------------------------------------------------------------------
# Held-out splits that keep the answers


def _cut(held, i, j, answers):
    return int(answers[held[i] != held[j]].sum())


def test_split_holds_out_whole_groups_of_compared_meshes():
    """8 groups of 5 meshes, compared only within their group: two whole groups held out."""
    groups = [range(5 * g, 5 * g + 5) for g in range(8)]
    i, j = np.array([p for g in groups for p in itertools.combinations(g, 2)]).T
    answers = np.ones(len(i), np.int64)
    split = split_meshes_for_pairs(40, 0.25, i, j, answers, np.random.default_rng(0))
    assert split.sum() == 10 and _cut(split, i, j, answers) == 0
    assert (split[i] == 1).sum() == 20  # the two groups' pairs stay, as held-out pairs
    random_cut = _cut(split_meshes(40, 0.25, np.random.default_rng(0)), i, j, answers)
    assert random_cut > 0


@pytest.mark.parametrize("seed", range(12))
def test_split_finds_the_fewest_crossings_of_small_folders(seed):
    """Against every choice of 3 held-out meshes among 9."""
    rng = np.random.default_rng(seed)
    pairs = sorted(
        {tuple(sorted(rng.choice(9, 2, replace=False))) for _ in range(rng.integers(6, 24))}
    )
    i, j = np.array(pairs).T
    answers = rng.integers(1, 3, len(i))
    split = split_meshes_for_pairs(9, 0.3, i, j, answers, np.random.default_rng(seed))
    best = min(
        _cut(np.isin(np.arange(9), held).astype(np.uint8), i, j, answers)
        for held in itertools.combinations(range(9), 3)
    )
    assert split.sum() == 3 and _cut(split, i, j, answers) == best


def test_split_keeps_more_answers_and_names_every_dropped_one(tmp_path, capsys):
    n, holdout = 40, 0.2
    rows = _random_rows(n, 240, 1)
    d = _folder(tmp_path / "meshes", n, rows)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = prepare_dataset("folder", tmp_path / "ds", holdout=holdout, seed=5,
                             source_options={"path": str(d)})  # fmt: skip
    [warning] = [w for w in caught if issubclass(w.category, DatasetWarning)]
    message = str(warning.message)
    # every answer whose meshes lie on two sides of the split, and no other, by its CSV line
    side = ds.mesh_split
    expected = {
        line: (f"m{a:02d}.obj", attr, f"m{b:02d}.obj")
        for line, (a, b, attr) in enumerate(rows, start=2)
        if side[a] != side[b]
    }
    named = {int(m[0]): (m[1], m[2], m[3]) for m in DROPPED.findall(message)}
    assert named == expected and len(expected) > 0
    assert message.startswith(f"{len(expected)} of the {len(rows)} answers from pairs.csv")
    # the kept answers are all there, split by their meshes' side
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    crossing_pairs = {tuple(sorted((a, b))) for a, b, _ in rows if side[a] != side[b]}
    assert meta["counts"]["pairs_dropped_across_split"] == len(crossing_pairs)
    kept = {tuple(sorted((a, b))) for a, b, _ in rows} - crossing_pairs
    assert {tuple(sorted(p)) for p in zip(ds.pairs.i, ds.pairs.j, strict=True)} == kept
    assert (ds.pairs.split == side[ds.pairs.i]).all()
    # fewer answers lost than by any of 20 random splits of the same size
    i, j = np.array([(a, b) for a, b, _ in rows]).T
    ones = np.ones(len(rows), np.int64)
    random_cuts = [_cut(split_meshes(n, holdout, np.random.default_rng(s)), i, j, ones)
                   for s in range(20)]  # fmt: skip
    assert len(expected) < min(random_cuts)
    # the command line prints it, one line per dropped answer after the summary
    code, _, err = _prepare(capsys, "--path", d, "--out", tmp_path / "cli", "--holdout", holdout,
                            "--seed", 5)  # fmt: skip
    assert code == 0 and f"rank3dgan: warning: {len(expected)} of the {len(rows)} answers" in err
    assert len(DROPPED.findall(err)) == len(expected)


def test_split_names_rows_merged_into_one_pair(tmp_path):
    """Two answers on one pair (two attributes) are both named when the pair is dropped."""
    rows = [(1, 0, "size"), (0, 1, "width"), (3, 2, "size"), (2, 3, "width")]
    d = _folder(tmp_path / "meshes", 4, rows)
    with pytest.warns(DatasetWarning) as caught:
        ds = prepare_dataset(
            "folder", tmp_path / "ds", holdout=0.25, source_options={"path": str(d)}
        )
    named = {int(m[0]): m[1:] for w in caught for m in DROPPED.findall(str(w.message))}
    side = ds.mesh_split
    expected = {
        line: (f"m{a:02d}.obj", attr, f"m{b:02d}.obj")
        for line, (a, b, attr) in enumerate(rows, start=2)
        if side[a] != side[b]
    }
    assert named == expected and len(expected) == 2  # one pair, both its answers


def test_repeated_answers_are_named(tmp_path):
    d = _folder(tmp_path / "meshes", 3, [(1, 0, "size"), (2, 1, "size"), (1, 0, "size")])
    with pytest.warns(DatasetWarning, match="line 4 repeats line 2"):
        ds = prepare_dataset(
            "folder", tmp_path / "ds", holdout=0.0, source_options={"path": str(d)}
        )
    assert len(ds.pairs) == 2


def test_sources_without_their_own_pairs_keep_the_random_split(tmp_path):
    from .conftest import write_pca_npz

    path = write_pca_npz(tmp_path / "m.npz")
    ds = prepare_dataset("pca-npz", tmp_path / "ds", 40, 20, ("pc0",), holdout=0.2, seed=7,
                         source_options={"path": str(path)})  # fmt: skip
    rng_split = np.random.default_rng(np.random.SeedSequence(7).spawn(3)[1])
    np.testing.assert_array_equal(ds.mesh_split, split_meshes(40, 0.2, rng_split))


def test_crossing_marks_pairs_on_two_sides():
    split = np.array([0, 1, 1, 0], np.uint8)
    np.testing.assert_array_equal(
        crossing(np.array([0, 1, 0]), np.array([3, 2, 1]), split), [False, False, True]
    )


def test_pairs_file_lines_survive_quoted_newlines(tmp_path):
    d = _folder(tmp_path / "meshes", 3, [])
    with open(d / "pairs.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["more", "less", "attribute", "note"])
        writer.writerow(["m1", "m0", "size", "two\nlines"])
        writer.writerow(["m2", "m1", "size", ""])
    from rank3dgan.data.folder_source import read_pairs_table

    table = read_pairs_table(d / "pairs.csv", [f"m{k}.obj" for k in range(3)])
    assert sorted(table.rows[:, 0].tolist()) == [3, 4]  # the file's lines, as an editor shows


def test_folder_meshes_keep_their_file_order_across_uv_seams(tmp_path):
    """An OBJ whose texture coordinates differ across faces keeps one vertex per ``v`` line."""
    from rank3dgan.data.folder_source import read_mesh

    lines = ["v 0 0 0", "v 1 0 0", "v 0 1 0", "v 0 0 1"]
    lines += [f"vt {u} {v}" for u, v in ((0, 0), (1, 0), (0, 1), (1, 1), (0.5, 0.5))]
    lines += ["f 1/1 3/3 2/2", "f 1/4 2/2 4/5", "f 2/2 3/3 4/5", "f 1/1 4/5 3/3"]
    (tmp_path / "uv.obj").write_text("\n".join(lines) + "\n")
    verts, faces = read_mesh(tmp_path / "uv.obj")
    np.testing.assert_array_equal(verts, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_array_equal(faces, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
