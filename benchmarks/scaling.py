"""How training cost grows with the mesh, the chart size, the batch and the data: start-up, step
time and peak memory of `rank3dgan train`, and the time of `rank3dgan prepare`.

Each row is one `rank3dgan train --preset cpu-body` subprocess (the CPU body preset, basis
head; ``OMP_NUM_THREADS`` threads, 1 by default) on a dataset made by `rank3dgan prepare`, for
``--steps`` GAN steps with no encoder, calibration, re-centring or evaluation. Start-up is the
process's wall-clock less the steps; the step time is the mean over the steps after the first
``log_every``; peak memory is the process's maximum resident set (``/usr/bin/time``). The axes:

- vertices: anny-body-lite (1,155) against anny-body (12,411), 1,000 meshes, charts at 32²;
- chart size: 32, 64 and 128 on 1,000 lite bodies (the generator's widths go on halving, 256
  ... 32 at 32², then 16 and 8);
- batch: 16, 32 (the preset's) and 64;
- data: 1,000, 3,000 and 10,000 lite bodies, for `prepare` and for training (an epoch is the
  training meshes over the batch, in steps).

Each axis gets its fitted growth, time ∝ size^k (least squares on the logs). Writes
``results/scaling.jsonl`` (one row per run, with the command) and ``results/scaling.md``.

    .venv/bin/python benchmarks/scaling.py [--steps 30] [--work DIR] [--device cpu|cuda]
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from common import RESULTS, append_row, machine, make_parser, read_rows, table_head, table_row

BASE = {"source": "anny-body-lite", "meshes": 1000, "chart_size": 32, "batch_size": 32}
AXES = {
    "vertices": [{"source": "anny-body-lite"}, {"source": "anny-body"}],
    "chart_size": [{"chart_size": 32}, {"chart_size": 64}, {"chart_size": 128}],
    "batch_size": [{"batch_size": 16}, {"batch_size": 32}, {"batch_size": 64}],
    "meshes": [{"meshes": 1000}, {"meshes": 3000}, {"meshes": 10000}],
}
"""Each axis's rows: the base configuration with these entries changed."""
VERTICES = {"anny-body-lite": 1155, "anny-body": 12411}


def _timed(command: list[str], env: dict) -> tuple[float, int, str]:
    """Wall-clock seconds, peak resident memory (MB) and stderr of one subprocess."""
    t = time.perf_counter()
    proc = subprocess.run(
        ["/usr/bin/time", "-f", "maxrss_kb=%M", *command], env=env, capture_output=True, text=True
    )
    seconds = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"failed ({proc.returncode}): {' '.join(command)}\n{proc.stderr[-2000:]}")
    peak = int(re.findall(r"maxrss_kb=(\d+)", proc.stderr)[-1]) // 1024
    return seconds, peak, proc.stderr


def prepare(work: Path, source: str, meshes: int, env: dict) -> tuple[Path, float, int]:
    """The dataset of ``meshes`` bodies of ``source`` (made once), its prepare time and memory."""
    out = work / f"{source}-{meshes}"
    record = work / f"{source}-{meshes}.json"
    if record.is_file() and out.is_dir():
        done = json.loads(record.read_text())
        return out, done["seconds"], done["peak_mb"]
    command = [sys.executable, "-m", "rank3dgan", "prepare", "--source", source, "--out",
               str(out), "--meshes", str(meshes), "--pairs", str(meshes), "--attributes",
               "weight", "--seed", "0", "--quiet"]  # fmt: skip
    seconds, peak, _ = _timed(command, env)
    record.write_text(json.dumps({"seconds": seconds, "peak_mb": peak}))
    return out, seconds, peak


def widths(size: int) -> list[int]:
    """The preset's generator widths (256 ... 32 for 32²), halved on for larger charts: one
    width per resolution from 4² to size²."""
    return [max(256 >> i, 8) for i in range(int(math.log2(size // 4)) + 1)]


def train_row(work: Path, config: dict, steps: int, device: str, env: dict) -> dict:
    """One training run of ``config``: start-up, step time, peak memory."""
    data, prep_s, prep_mb = prepare(work, config["source"], config["meshes"], env)
    run = work / "runs" / "-".join(f"{k}{v}" for k, v in config.items())
    sets = {"chart_size": config["chart_size"], "batch_size": config["batch_size"],
            "pair_batch_size": config["batch_size"] // 2, "encoder_steps": 0,
            "calibrate": False, "recentre": False, "eval_every": steps + 1,
            "sample_every": 0, "checkpoint_every": steps + 1, "snapshot_every": 0,
            "generator_widths": ",".join(str(w) for w in widths(config["chart_size"]))}  # fmt: skip
    command = [
        sys.executable,
        "-m",
        "rank3dgan",
        "train",
        "--preset",
        "cpu-body",
        "--data",
        str(data),
        "--out",
        str(run),
        "--steps",
        str(steps),
        "--device",
        device,
    ]
    for key, value in sets.items():
        command += ["--set", f"{key}={value}"]
    if run.exists():
        import shutil

        shutil.rmtree(run)
    seconds, peak, _ = _timed(command, env)
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    timed = [(e["step"], e["time"]) for e in log if "loss/critic" in e or "loss/wgan" in e]
    (s0, t0), (s1, t1) = timed[0], timed[-1]
    step_s = (t1 - t0) / max(s1 - s0, 1)
    train_meshes = int(round(config["meshes"] * 0.9))
    return {
        **config,
        "vertices": VERTICES[config["source"]],
        "steps": steps,
        "step_s": step_s,
        "startup_s": seconds - step_s * steps,
        "peak_mb": peak,
        "epoch_s": step_s * train_meshes / config["batch_size"],
        "prepare_s": prep_s,
        "prepare_peak_mb": prep_mb,
        "threads": env.get("OMP_NUM_THREADS"),
        "device": device,
    }


def growth(xs: list[float], ys: list[float]) -> float:
    """k of y ∝ x^k, least squares on the logs."""
    lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly, strict=True)) / sum(
        (a - mx) ** 2 for a in lx
    )


def page(rows: list[dict], note: str = "") -> str:
    """results/scaling.md from the rows of one run, with a note on how it was run."""
    lines = ["# Training cost against the mesh, the chart size, the batch and the data", "",
             "Made by `python benchmarks/scaling.py` (its docstring says what each figure is); "
             "each row's command is in `scaling.jsonl`.", ""]  # fmt: skip
    if note:
        lines += [note, ""]
    for axis in AXES:
        sub = [r for r in rows if r["axis"] == axis]
        if not sub:
            continue
        key = "vertices" if axis == "vertices" else axis
        lines += [f"## {axis.replace('_', ' ')}", ""]
        lines += table_head([key, "start-up s", "step ms", "epoch s", "peak MB", "prepare s",
                             "prepare peak MB"])  # fmt: skip
        for r in sub:
            cells = [str(r[key]), f"{r['startup_s']:.1f}", f"{1000 * r['step_s']:.0f}",
                     f"{r['epoch_s']:.0f}", str(r["peak_mb"]), f"{r['prepare_s']:.0f}",
                     str(r["prepare_peak_mb"])]  # fmt: skip
            lines.append(table_row(cells))
        xs = [float(r[key]) for r in sub]
        fields = (("step time", "step_s"), ("start-up", "startup_s"), ("peak memory", "peak_mb"),
                  ("prepare", "prepare_s"))  # fmt: skip
        fits = {name: growth(xs, [r[field] for r in sub]) for name, field in fields}
        lines += ["", "Fitted growth, time ∝ size^k: " + ", ".join(
            f"{name} k = {k:.2f}" for name, k in fits.items()), ""]  # fmt: skip
    head = rows[0]
    lines += [
        f"Machine: {head['machine']}; threads {head['threads']}; device {head['device']}.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--steps", type=int, default=30, help="GAN steps per run (30)")
    parser.add_argument("--work", default="out/scaling", help="datasets and runs (kept)")
    parser.add_argument("--device", default="cpu", help="cpu or cuda")
    parser.add_argument("--axes", nargs="+", default=list(AXES), choices=list(AXES))
    parser.add_argument("--note", default="", help="written under the page's title")
    parser.add_argument("--table", action="store_true",
                        help="only rewrite scaling.md from scaling.jsonl (the latest row of "
                        "each axis and size)")  # fmt: skip
    args = parser.parse_args()
    if args.table:
        latest = {}
        for row in read_rows(RESULTS / "scaling.jsonl"):
            key = "vertices" if row["axis"] == "vertices" else row["axis"]
            latest[(row["axis"], row[key])] = row
        (RESULTS / "scaling.md").write_text(page(list(latest.values()), args.note))
        print(f"wrote {RESULTS / 'scaling.md'}")
        return
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    rows = []
    for axis in args.axes:
        for change in AXES[axis]:
            row = train_row(work, {**BASE, **change}, args.steps, args.device, env)
            row = append_row(RESULTS / "scaling.jsonl", {"axis": axis, **row,
                                                         "machine": machine()})  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
    (RESULTS / "scaling.md").write_text(page(rows, args.note))
    print(f"wrote {RESULTS / 'scaling.md'}")


if __name__ == "__main__":
    main()
