"""``rank3dgan pairs add``: answers become a ranked attribute of an existing dataset (its own
held-out pairs, the meshes kept), bad rows are refused with their line and nothing is written,
and train / baseline train / edit then work on the new attribute."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rank3dgan.data import load_dataset
from rank3dgan.data.errors import DatasetError
from rank3dgan.labels import LabelSession, SimulatedLabeller, hidden_values
from rank3dgan.labels.add_pairs import add_answer_pairs


@pytest.fixture(scope="module")
def labelled(build_once):
    """A 60-mesh dataset and 80 simulated answers about its hidden muscle parameter."""
    from rank3dgan.data import prepare_dataset

    def make(folder):
        prepare_dataset("anny-body-lite", folder / "data", n_meshes=60, n_pairs=20, seed=0)
        session = LabelSession(folder / "data", "athletic", folder / "answers.csv", seed=0)
        muscle = hidden_values(session.dataset, "muscle")
        SimulatedLabeller(muscle, flip=0.1, same_band=0.05).run(session, 80)
        session.close()

    return build_once("label-pairs-add", make)


@pytest.fixture
def data(labelled, tmp_path):
    shutil.copytree(labelled / "data", tmp_path / "data")
    return tmp_path / "data"


def run_cli(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "rank3dgan", *map(str, args)], capture_output=True, text=True
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_pairs_add_makes_a_ranked_attribute_and_keeps_every_answer(data, labelled):
    before = load_dataset(data)
    out = run_cli("pairs", "add", data, "--answers", labelled / "answers.csv", "--attribute",
                  "athletic").stdout  # fmt: skip
    ds = load_dataset(data, verify="full")
    assert ds.attribute_names == ("weight", "athletic")
    assert np.isnan(ds.attributes[:, 1]).all()
    assert np.array_equal(ds.attributes[:, 0], before.attributes[:, 0])
    assert np.array_equal(np.asarray(ds.verts), np.asarray(before.verts))
    assert np.array_equal(ds.mesh_split, before.mesh_split)
    # the old pairs are there, unchanged, with -1 for the new attribute
    old = ds.pairs.labels[:, 0] >= 0
    assert old.sum() == len(before.pairs) and (ds.pairs.labels[old, 1] == -1).all()
    new = ds.pairs.labels[:, 1] >= 0
    split = ds.mesh_split
    assert (split[ds.pairs.i[new]] == ds.pairs.split[new]).all()
    assert (split[ds.pairs.j[new]] == ds.pairs.split[new]).all()
    assert (ds.pairs.split[new] == 1).sum() > 0  # its own held-out pairs
    info = ds.meta["labelled"]["athletic"]
    assert info["answers"] == 80 and info["answers_across_split"] == 0
    assert info["pairs_train"] + info["pairs_holdout"] + info["pairs_unordered"] == 80
    assert f"{info['pairs_train']} training pairs" in out
    # labels agree with the hidden order far more often than chance
    muscle = hidden_values(ds, "muscle")
    i, j, lab = ds.pairs.i[new], ds.pairs.j[new], ds.pairs.labels[new, 1]
    assert ((muscle[i] > muscle[j]) == (lab == 1)).mean() > 0.8
    # a second add of the same name is refused unless --replace
    again = run_cli("pairs", "add", data, "--answers", labelled / "answers.csv",
                    "--attribute", "athletic", check=False)  # fmt: skip
    assert again.returncode == 2 and "--replace" in again.stderr
    run_cli("pairs", "add", data, "--answers", labelled / "answers.csv", "--attribute",
            "athletic", "--replace")  # fmt: skip
    assert load_dataset(data).attribute_names == ("weight", "athletic")


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("3,999,left", "unknown"),
        ("4,4,right", "compared with itself"),
        ("3,4,bigger", "not one of"),
        ("x,4,left", "must be an integer"),
        ("3,4", "expected 3 fields"),
    ],
)
def test_a_bad_row_is_refused_with_its_line_and_nothing_is_written(data, tmp_path, row, message):
    answers = tmp_path / "answers.csv"
    answers.write_text(f"left,right,answer\n1,2,left\n{row}\n5,6,right\n")
    stamp = (data / "dataset.json").read_bytes()
    with pytest.raises(DatasetError, match=rf"answers.csv:3: .*{message}"):
        add_answer_pairs(data, answers, "athletic")
    proc = run_cli("pairs", "add", data, "--answers", answers, "--attribute", "athletic",
                   check=False)  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and ":3:" in proc.stderr
    assert (data / "dataset.json").read_bytes() == stamp
    assert not [p for p in data.parent.iterdir() if p.name.startswith(".data.")]


def test_answers_across_the_split_are_named_row_by_row(data, tmp_path):
    ds = load_dataset(data)
    train, held = np.flatnonzero(ds.mesh_split == 0), np.flatnonzero(ds.mesh_split == 1)
    answers = tmp_path / "answers.csv"
    rows = [f"{train[k]},{train[k + 1]},left" for k in range(10)]
    rows.append(f"{train[0]},{held[0]},right")
    answers.write_text("left,right,answer\n" + "\n".join(rows) + "\n")
    report = add_answer_pairs(data, answers, "athletic")
    assert report.train == 10 and len(report.across) == 1
    assert report.across[0].startswith("row 12: meshes")
    assert "1 answers not used" in report.summary()
    assert load_dataset(data).meta["labelled"]["athletic"]["answers_across_split"] == 1


def test_train_baseline_and_edit_work_on_the_new_attribute(data, labelled, tmp_path):
    import tinymodels

    add_answer_pairs(data, labelled / "answers.csv", "athletic")
    # the preset names weight; asked for athletic it trains athletic alone
    run = tmp_path / "run"
    overrides = [f"--set={k}={v}" for k, v in tinymodels.TINY.items() if k != "attributes"]
    run_cli("train", "--preset", "cpu-body", "--data", data, "--out", run, "--steps", "3",
            "--set", "attributes=athletic", *overrides)  # fmt: skip
    config = json.loads((run / "config.json").read_text())
    assert config["config"]["attributes"] == ["athletic"]
    run_cli("baseline", "train", "--kind", "linear", "--data", data, "--out", tmp_path / "lin")
    ds = load_dataset(data)
    mesh = tmp_path / "body.obj"
    import trimesh

    trimesh.Trimesh(np.asarray(ds.verts[0]), ds.faces, process=False).export(mesh)
    run_cli("edit", "--checkpoint", run / "checkpoint-last.pt", "--mesh", mesh, "--attribute",
            "athletic", "--to", "0.5", "--out", tmp_path / "edited.obj")  # fmt: skip
    assert (tmp_path / "edited.obj").exists()
