"""Two ``rank3dgan prepare`` runs started together on an empty anny cache both succeed, build
it once between them and leave it intact."""

from __future__ import annotations

import json
import os
import subprocess
import sys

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
