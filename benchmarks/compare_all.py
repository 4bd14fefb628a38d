"""Remake compare.md in one command (`make compare`): prepare each dataset, train every
comparison system and chart FCN that is missing, evaluate every system afresh, write the table.

For each dataset of ``compare.py`` (lite: body weight, arms: raised arms, face: happy), in
order: the dataset by its model card's `rank3dgan prepare` command when its folder is missing;
the chart FCN (`rank3dgan train-fcn`, 400 steps) when ``runs/compare/<dataset>-fcn.pt`` is
missing; each baseline (`rank3dgan baseline train --kind K`, the kind's default preset) whose
``runs/compare/<dataset>-<kind>/checkpoint-last.pt`` is missing; then one `compare.py` call that
evaluates the shipped Rank3DGAN file and every baseline, distribution columns included; at the
end `compare.py --table`. What exists is reused, so a run that stops goes on where it stopped.
Each step runs in its own process with one torch thread and is printed before it starts.

    python benchmarks/compare_all.py [--datasets lite arms face] [--dry-run] [--quick]

``--dry-run`` prints what is missing and the commands that would make it, and runs nothing.
``--quick`` evaluates with compare.py's smoke sizes (the systems are trained as documented).
Training every system from nothing takes hours on 2 CPU cores (voxel and AtlasNet about half
an hour each per dataset).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

from common import make_parser
from compare import DATASETS

ROOT = Path(__file__).resolve().parents[1]
RUNS = Path("runs/compare")
PLAN = {
    "lite": {
        "prepare": ["--source", "anny-body-lite", "--attributes", "weight"],
        "model": "models/body-weight-cpu.pt",
        "kinds": ("linear", "gmm", "voxel", "atlasnet"),
    },
    "arms": {
        "prepare": ["--source", "anny-arms", "--lite", "--attributes", "raised_arms"],
        "model": "models/arms-raised-cpu.pt",
        "kinds": ("linear", "gmm", "voxel", "atlasnet"),
    },
    "face": {
        "prepare": [
            "--source",
            "anny-face",
            "--attributes",
            "happy",
            "--spread",
            "range",
            "--pair-gap",
            "0.2",
        ],  # fmt: skip
        "model": "models/face-happy-cpu.pt",
        "kinds": ("linear", "gmm", "atlasnet"),  # voxels need closed meshes; the face is open
    },
}
"""Per dataset of compare.py (whose ``DATASETS`` name its folder): the card's prepare flags
(3,000 meshes and pairs, seed 0 are added), the shipped model it compares, and the baselines
that apply to it."""
NAMES = {"linear": "linear", "gmm": "gmm", "voxel": "voxel", "atlasnet": "AtlasNet"}


def rank3dgan(*args: str) -> list[str]:
    return [sys.executable, "-m", "rank3dgan", *args]


def steps(key: str, quick: bool = False) -> list[tuple[str, list[str] | None]]:
    """The (what, command) steps of one dataset; command None where it is already there."""
    spec = PLAN[key]
    data, fcn = DATASETS[key]["data"], RUNS / f"{key}-fcn.pt"
    out = []
    prepare = rank3dgan("prepare", *spec["prepare"], "--meshes", "3000", "--pairs", "3000",
                        "--seed", "0", "--out", data)  # fmt: skip
    out.append((f"{key}: dataset {data}", None if (ROOT / data).is_dir() else prepare))
    train_fcn = rank3dgan("train-fcn", "--data", data, "--out", str(fcn), "--steps", "400")
    out.append((f"{key}: chart FCN {fcn}", None if (ROOT / fcn).is_file() else train_fcn))
    systems = ["--system", f"Rank3DGAN={spec['model']}"]
    for kind in spec["kinds"]:
        run = RUNS / f"{key}-{kind}"
        checkpoint = run / "checkpoint-last.pt"
        train = rank3dgan("baseline", "train", "--kind", kind, "--data", data, "--out", str(run),
                          "--overwrite")  # fmt: skip
        out.append(
            (f"{key}: {kind} {checkpoint}", None if (ROOT / checkpoint).is_file() else train)
        )
        systems += ["--system", f"{NAMES[kind]}={checkpoint}"]
    compare = [sys.executable, "benchmarks/compare.py", "--dataset", key, "--fcn", str(fcn),
               *systems, *(["--quick"] if quick else [])]  # fmt: skip
    out.append((f"{key}: evaluate every system", compare))
    return out


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--datasets", nargs="+", default=list(PLAN), choices=list(PLAN))
    parser.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    parser.add_argument("--quick", action="store_true", help="compare.py's smoke sizes")
    args = parser.parse_args()
    plan = [step for key in args.datasets for step in steps(key, args.quick)]
    plan.append(("the table: compare.md and its figures",
                 [sys.executable, "benchmarks/compare.py", "--table"]))  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for what, command in plan:
        if command is None:
            print(f"compare: {what}: there")
            continue
        print(f"compare: {what}: {shlex.join(command)}", flush=True)
        if args.dry_run:
            continue
        done = subprocess.run(command, cwd=ROOT, env=env)
        if done.returncode != 0:
            raise SystemExit(f"compare: {what} failed (exit {done.returncode}); fix it and run "
                             "again: what is done is kept")  # fmt: skip


if __name__ == "__main__":
    main()
