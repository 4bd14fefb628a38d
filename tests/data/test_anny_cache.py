"""Two ``rank3dgan prepare`` runs started together on an empty anny cache both succeed, build
it once between them and leave it intact."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from rank3dgan.data import load_dataset


def test_two_processes_on_an_empty_cache_both_succeed(tmp_path):
    env = {**os.environ, "RANK3DGAN_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "rank3dgan",
                "prepare",
                "--source",
                "anny-body-lite",
                "--out",
                str(tmp_path / f"data{k}"),
                "--meshes",
                "4",
                "--pairs",
                "2",
                "--quiet",
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for k in range(2)
    ]
    results = [p.communicate(timeout=900) for p in procs]
    for proc, (_, err) in zip(procs, results, strict=True):
        assert proc.returncode == 0, err
    built = [err.count("building the anny model cache") for _, err in results]
    assert sorted(built) == [0, 1]  # one built it, the other waited and found it ready
    a, b = (load_dataset(tmp_path / f"data{k}") for k in range(2))
    assert a.meta["content_hash"] == b.meta["content_hash"]
    cache = tmp_path / "cache" / "anny"
    ready = json.loads((cache / "rank3dgan-ready.json").read_text())
    assert ready["files"] and all((cache / f).exists() for f in ready["files"])
    assert not list(cache.glob("rank3dgan-ready.json.tmp-*"))
    assert not [p for p in cache.glob("v*/*.safetensors") if p.name.startswith("load_data_")]


def test_the_cache_lock_is_reentrant_within_a_process(tmp_path):
    """A process that holds the lock (``ensure_cache`` building) and asks for it again, say
    from a caller that locked first, goes on instead of waiting for itself (a fresh CI clone
    once hung there)."""
    code = (
        "from pathlib import Path\n"
        "from rank3dgan.data import anny_model\n"
        f"root = Path({str(tmp_path)!r}) / 'anny'\n"
        "with anny_model._cache_lock(root):\n"
        "    with anny_model._cache_lock(root):\n"
        "        pass\n"
        "    assert anny_model._held == 1\n"
        "assert anny_model._held == 0\n"
        "print('ok')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == "ok"


def test_a_lock_held_by_another_process_is_waited_for_then_reported(tmp_path, monkeypatch):
    import fcntl

    from rank3dgan.data import anny_model

    root = tmp_path / "anny"
    monkeypatch.setattr(anny_model, "LOCK_WAIT_S", 0.5)
    with open(tmp_path / "anny.lock", "w") as other:  # another open file: another holder
        fcntl.flock(other, fcntl.LOCK_EX)
        with pytest.raises(RuntimeError, match=r"waited .*anny\.lock"):
            with anny_model._cache_lock(root):
                pass
        fcntl.flock(other, fcntl.LOCK_UN)
    with anny_model._cache_lock(root):  # free again
        assert anny_model._held == 1
