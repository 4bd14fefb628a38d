"""The benchmark scripts stay listed and runnable: every script in benchmarks/ has a row in
benchmarks/README.md's table, and its ``--help`` (and each subcommand's) runs without importing
torch, so it loads no anny model and trains nothing; benchmarks/common.py's helpers do what the
scripts rely on.

Runs each ``--help`` in a fresh interpreter (about 0.2 s each); no anny, no training.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
SHARED = frozenset({"common.py"})
"""Modules the scripts import, not scripts themselves."""
SCRIPTS = sorted(path.name for path in BENCHMARKS.glob("*.py") if path.name not in SHARED)
HEAVY = ("torch", "trimesh")
"""Modules a script's ``--help`` must not import (seconds each on a busy machine)."""

DRIVER = f"""
import runpy, sys
folder, script, *args = sys.argv[1:]
sys.path.insert(0, folder)
sys.argv = [script, *args]
code = 0
try:
    runpy.run_path(script, run_name="__main__")
except SystemExit as stop:
    code = stop.code
print("HEAVY:" + ",".join(m for m in {HEAVY!r} if m in sys.modules))
sys.exit(code)
"""
"""Runs a script as ``python benchmarks/NAME.py ARGS`` does, then names the heavy modules it
imported."""


def readme_table() -> list[str]:
    """The scripts of benchmarks/README.md's table, in order: the rows under its header, up to
    the first line that is not a row (a blank line ends a markdown table)."""
    lines = (BENCHMARKS / "README.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| script |"))
    names = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        names.append(line.split("|")[1].strip().strip("`"))
    return names


def test_readme_lists_every_script_once():
    listed = readme_table()
    assert len(listed) == len(set(listed)), f"listed twice in benchmarks/README.md: {listed}"
    missing = sorted(set(SCRIPTS) - set(listed))
    stale = sorted(set(listed) - set(SCRIPTS))
    assert not missing, f"benchmarks/README.md's table has no row for {missing}"
    assert not stale, f"benchmarks/README.md's table lists scripts that are gone: {stale}"


def run_script(script: str, *args: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """(the finished process, the heavy modules it imported) of one script run."""
    env = {**os.environ, "RANK3DGAN_CACHE": "/proc/none"}  # any anny load fails
    done = subprocess.run(
        [sys.executable, "-c", DRIVER, str(BENCHMARKS), str(BENCHMARKS / script), *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    heavy = re.search(r"^HEAVY:(.*)$", done.stdout, flags=re.M)
    return done, (heavy.group(1).split(",") if heavy and heavy.group(1) else [])


def subcommands(help_text: str) -> list[str]:
    """The subcommands a ``--help`` lists: ``{a,b}`` first under "positional arguments"."""
    match = re.search(r"^positional arguments:\n\s+\{([\w,-]+)\}", help_text, flags=re.M)
    return match.group(1).split(",") if match else []


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_runs_without_torch(script):
    done, heavy = run_script(script, "--help")
    assert done.returncode == 0, f"{script} --help failed:\n{done.stderr}"
    assert done.stdout.startswith("usage:"), f"{script} --help printed no usage:\n{done.stdout}"
    assert not heavy, f"{script} --help imports {heavy}: import them where they are used"
    for name in subcommands(done.stdout):
        sub, heavy = run_script(script, name, "--help")
        assert sub.returncode == 0, f"{script} {name} --help failed:\n{sub.stderr}"
        assert sub.stdout.startswith("usage:"), f"{script} {name} --help printed no usage"
        assert not heavy, f"{script} {name} --help imports {heavy}"


def test_the_help_check_fires(tmp_path):
    """A script that imports torch at the top, or that fails, is caught."""
    heavy = tmp_path / "heavy.py"
    heavy.write_text(  # stands in for `import torch`, without its seconds
        "import argparse, sys\nsys.modules['torch'] = sys\nargparse.ArgumentParser().parse_args()\n"
    )
    done, imported = run_script(str(heavy), "--help")
    assert done.returncode == 0 and imported == ["torch"]
    broken = tmp_path / "broken.py"
    broken.write_text("raise SystemExit(3)\n")
    assert run_script(str(broken), "--help")[0].returncode == 3
    assert subcommands("usage: x\n\npositional arguments:\n  {a,b-c}\n") == ["a", "b-c"]
    assert subcommands("usage: x [--k {1,2}]\n\noptions:\n  --k {1,2}\n") == []


@pytest.fixture(scope="module")
def common():
    spec = importlib.util.spec_from_file_location("common", BENCHMARKS / "common.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_system_arguments_need_a_name_and_a_path(common):
    parser = argparse.ArgumentParser()
    common.add_systems(parser)
    args = parser.parse_args(["--system", "gan=runs/a/checkpoint-last.pt", "--system", "b=x=y"])
    assert args.system == [("gan", "runs/a/checkpoint-last.pt"), ("b", "x=y")]
    for bad in ("runs/a/checkpoint-last.pt", "=x.pt", "gan="):
        with pytest.raises(argparse.ArgumentTypeError, match="NAME=CHECKPOINT"):
            common.system_spec(bad)


def test_rows_keep_their_command_line(common, tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["benchmarks/diversity.py", "--label", "a b"])
    store = tmp_path / "results" / "rows.jsonl"
    common.append_row(store, {"system": "gan"})
    common.append_row(store, {"system": "linear", "command": "rank3dgan train"})
    rows = common.read_rows(store)
    assert rows == [
        {"system": "gan", "command": "benchmarks/diversity.py --label 'a b'"},
        {"system": "linear", "command": "rank3dgan train"},
    ]
    assert json.loads(store.read_text().splitlines()[0]) == rows[0]
    assert common.read_rows(tmp_path / "none.jsonl") == []


def test_tables_and_cells(common):
    assert common.table_head(["a", "b"]) == ["| a | b |", "|---|---|"]
    assert common.table_row(["1", ""]) == "| 1 |  |"
    assert [common.cell(x) for x in (None, float("nan"), 0.125, 2)] == ["–", "–", "0.12", "2.00"]
    assert common.cell(0.5, "+.1f") == "+0.5"


def test_compare_all_plans_every_system_of_each_dataset_and_the_table():
    """``make compare``'s plan (--dry-run runs nothing): per dataset its data, FCN and each
    baseline that applies, either there or with the command that makes it, then one evaluation
    naming every system, and the table last."""
    done, heavy = run_script("compare_all.py", "--dry-run", "--datasets", "lite", "face")
    assert done.returncode == 0, done.stderr
    assert not heavy
    lines = [line for line in done.stdout.splitlines() if line.startswith("compare: ")]
    assert lines[-1].endswith("benchmarks/compare.py --table")
    for key, kinds in (("lite", ("linear", "gmm", "voxel", "atlasnet")),
                       ("face", ("linear", "gmm", "atlasnet"))):  # fmt: skip
        mine = [line for line in lines if line.startswith(f"compare: {key}: ")]
        for kind in kinds:
            (step,) = [line for line in mine if f"runs/compare/{key}-{kind}/checkpoint" in line
                       and "evaluate" not in line]  # fmt: skip
            assert step.endswith(": there") or f"baseline train --kind {kind}" in step
        (evaluate,) = [line for line in mine if "evaluate every system" in line]
        assert evaluate.count("--system ") == 1 + len(kinds)
        assert f"--fcn runs/compare/{key}-fcn.pt" in evaluate
    assert not any("face-voxel" in line for line in lines)  # voxels need closed meshes
