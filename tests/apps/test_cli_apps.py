"""The generate / edit / transfer subcommands: they work, and every bad input exits with status
2, one ``error:`` line, no traceback and no file written."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from rank3dgan.apps.meshio import write_mesh
from rank3dgan.cli import main as cli_main


def _listing(folder) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _fails(argv, capsys, tmp_path, expect: str) -> str:
    before = _listing(tmp_path)
    code = cli_main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rank3dgan: error: "), err
    assert "Traceback" not in err and expect in lines[0], err
    assert _listing(tmp_path) == before  # nothing written, no staging folder left
    return lines[0]


def test_commands_run_and_report(tiny_checkpoint, real_meshes, tmp_path, capsys):
    ck = str(tiny_checkpoint)
    assert (
        cli_main(
            [
                "generate",
                "--checkpoint",
                ck,
                "--attribute",
                "weight",
                "--steps",
                "2",
                "--out",
                str(tmp_path / "g"),
                "--size",
                "64",
            ]
        )
        == 0
    )
    assert "wrote 2 meshes, grid.png, latents.json" in capsys.readouterr().out
    assert (
        cli_main(
            [
                "edit",
                "--checkpoint",
                ck,
                "--mesh",
                str(real_meshes[0]),
                "--attribute",
                "weight",
                "--steps",
                "2",
                "--out",
                str(tmp_path / "e"),
                "--size",
                "64",
            ]
        )
        == 0
    )
    assert "encoded weight r* = " in capsys.readouterr().out
    assert (
        cli_main(
            [
                "transfer",
                "--checkpoint",
                ck,
                "--reference",
                str(real_meshes[1]),
                "--target",
                str(real_meshes[0]),
                "--attribute",
                "weight",
                "--out",
                str(tmp_path / "t.obj"),
            ]
        )
        == 0
    )
    assert "reference r = " in capsys.readouterr().out and (tmp_path / "t.obj").is_file()


@pytest.fixture(scope="module")
def bad_meshes(tiny_model, tmp_path_factory):
    """Meshes edit must refuse: another topology, centimetres."""
    import trimesh

    folder = tmp_path_factory.mktemp("bad")
    sphere = trimesh.creation.icosphere(3)
    write_mesh(sphere.vertices, sphere.faces, folder / "sphere.obj")
    verts = np.asarray(tiny_model.model.template_verts) * 100
    write_mesh(verts, tiny_model.model.faces, folder / "body-cm.obj")
    return folder


def _cases(ck, good, bad, out):
    """(argv, expected text in the error line)."""
    sphere, cm = bad / "sphere.obj", bad / "body-cm.obj"
    missing = out.parent / "missing.pt"
    gen = ["generate", "--checkpoint", ck, "--out", out]
    edit = ["edit", "--checkpoint", ck, "--out", out]
    tr = ["transfer", "--checkpoint", ck, "--out", out.with_suffix(".obj")]
    return [
        (["generate", "--checkpoint", missing, "--out", out], "no checkpoint there"),
        (["edit", "--checkpoint", missing, "--mesh", good, "--out", out], "no checkpoint"),
        (
            [
                "transfer",
                "--checkpoint",
                missing,
                "--reference",
                good,
                "--target",
                good,
                "--out",
                out.with_suffix(".obj"),
            ],
            "no checkpoint",
        ),
        ([*gen, "--attribute", "bmi"], "unknown attribute 'bmi'; this model has: weight, height"),
        ([*gen, "--r", "bmi=0.2"], "unknown attribute 'bmi'"),
        ([*edit, "--mesh", good, "--attribute", "bmi"], "unknown attribute"),
        ([*tr, "--reference", good, "--target", good, "--attribute", "bmi"], "unknown attribute"),
        ([*gen, "--attribute", "weight", "--r", "height=1.5"], "outside [-1, 1]"),
        ([*gen, "--r", "height=lots"], "--r expects NAME=VALUE"),
        ([*edit, "--mesh", good, "--attribute", "weight", "--to", "-2"], "outside [-1, 1]"),
        ([*edit, "--mesh", sphere, "--attribute", "weight"], "vertices; the model's template"),
        ([*edit, "--mesh", cm, "--attribute", "weight"], "looks like centimetres"),
        ([*edit, "--mesh", out.parent / "nope.obj", "--attribute", "weight"], "no such file"),
        ([*tr, "--reference", sphere, "--target", good, "--attribute", "weight"], "template"),
        ([*tr, "--reference", good, "--target", cm, "--attribute", "weight"], "centimetres"),
        ([*edit, "--mesh", good], "give --attribute"),
        ([*gen, "--steps", "1"], "--steps must be >= 2"),
        ([*gen, "--attribute", "weight", "--steps", "40", "--count", "30"], "at most 1000"),
        (["generate", "--out", out], "give --checkpoint"),
        (["generate", "--latents", out.parent / "none.json", "--out", out], "no such file"),
    ]


def test_bad_inputs_exit_2_with_one_line(
    tiny_checkpoint, real_meshes, bad_meshes, tmp_path, capsys
):
    work = tmp_path / "work"
    work.mkdir()
    for argv, expect in _cases(str(tiny_checkpoint), real_meshes[0], bad_meshes, work / "out"):
        _fails(argv, capsys, work, expect)


def test_unwritable_outputs_are_refused(tiny_checkpoint, real_meshes, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    ck, good = str(tiny_checkpoint), real_meshes[0]
    _fails(
        ["generate", "--checkpoint", ck, "--out", blocker / "sub"],
        capsys,
        tmp_path,
        "cannot write there",
    )
    _fails(["generate", "--checkpoint", ck, "--out", blocker], capsys, tmp_path, "not a folder")
    _fails(
        [
            "edit",
            "--checkpoint",
            ck,
            "--mesh",
            good,
            "--attribute",
            "weight",
            "--to",
            "0.5",
            "--out",
            blocker / "x.obj",
        ],
        capsys,
        tmp_path,
        "does not exist",
    )
    _fails(
        [
            "transfer",
            "--checkpoint",
            ck,
            "--reference",
            good,
            "--target",
            good,
            "--attribute",
            "weight",
            "--out",
            blocker / "x.obj",
        ],
        capsys,
        tmp_path,
        "does not exist",
    )
    if os.geteuid() != 0:  # root writes anywhere; the read-only case needs a normal user
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o555)
        _fails(
            ["generate", "--checkpoint", ck, "--out", locked / "g"],
            capsys,
            tmp_path,
            "cannot write there",
        )


def test_a_latents_file_of_another_checkpoint_is_refused(tiny_checkpoint, tmp_path, capsys):
    cli_main(
        [
            "generate",
            "--checkpoint",
            str(tiny_checkpoint),
            "--steps",
            "2",
            "--attribute",
            "weight",
            "--out",
            str(tmp_path / "g"),
            "--size",
            "32",
        ]
    )
    other = tmp_path / "other.pt"
    other.write_bytes(tiny_checkpoint.read_bytes())
    with open(other, "ab") as handle:  # same weights, other bytes: another checkpoint file
        handle.write(b"\0")
    capsys.readouterr()
    _fails(
        [
            "generate",
            "--latents",
            tmp_path / "g" / "latents.json",
            "--checkpoint",
            other,
            "--out",
            tmp_path / "r",
        ],
        capsys,
        tmp_path,
        "differs from",
    )


def test_console_script_exit_status_and_no_traceback(tmp_path):
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "rank3dgan",
            "generate",
            "--checkpoint",
            str(tmp_path / "no.pt"),
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert run.stderr.strip().startswith("rank3dgan: error:") and not (tmp_path / "out").exists()
