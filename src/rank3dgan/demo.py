"""``make demo``: the main job on the built-in data (the anny body model from PyPI).

With the shipped models (``models/body-weight-cpu.pt``, ``face-happy-cpu.pt``,
``body-weight-gender-cpu.pt``, ``arms-raised-cpu.pt``, ``face-age-gender-cpu.pt``,
``face-expressions-cpu.pt``) the demo generates the weight, happy and raised-arms sweeps, the
body's weight x gender plane, the face's age x gender plane and a sweep of each of the six
face expressions (``face-expressions/sweeps.png``): OBJ meshes, ``grid.png`` and
``latents.json`` under ``out/demo/``. Until they are trained, it runs the geometry core on
the built-in anny bodies instead: each template's multi-chart tensor, a picture of the charts
and the mesh -> charts -> mesh round-trip report (errors in mm).

``make demo-train`` (``python -m rank3dgan.demo --train``) remakes ``body-weight-cpu`` from
scratch: it prepares the card's data (3000 anny-body-lite meshes, 3000 weight comparisons,
seed 0), trains the ``body-weight-cpu`` preset (600 GAN steps, then 150 encoder steps) and
generates a weight sweep, all under ``out/demo-train/``: about 4 min on a quiet 2-core machine
once set up (measured: 3 min 50 s, of which 2 min 40 s the GAN and 55 s the encoder), about
twice that with other work on the cores.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

OUT = Path("out/demo")
PRESET = "body-weight-cpu"
"""What ``make demo-train`` trains: the preset of the shipped body model."""
MODELS = Path(__file__).resolve().parents[2] / "models"
EACH = ("*",)
SHIPPED = (
    ("body-weight-cpu.pt", ("weight",), "body-weight"),
    ("face-happy-cpu.pt", ("happy",), "face-happy"),
    ("body-weight-gender-cpu.pt", ("weight", "gender"), "body-weight-gender"),
    ("arms-raised-cpu.pt", ("raised_arms",), "arms-raised"),
    ("face-age-gender-cpu.pt", ("age", "gender"), "face-age-gender"),
    ("face-expressions-cpu.pt", EACH, "face-expressions"),
)
"""(checkpoint in models/, attributes swept (two: a plane; ``EACH``: a sweep of each of the
model's sliders, the others at 0, and one picture of them all), output folder under out/demo/)."""


def run_roundtrip_demo(out: Path = OUT) -> list[dict]:
    """Round trip of the built-in anny templates; writes charts PNGs and a JSON report.

    Returns:
        One report dict per template.
    """
    from rank3dgan.atomic import atomic_path
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.charts.picture import save_chart_png
    from rank3dgan.charts.roundtrip import roundtrip
    from rank3dgan.data import get_source

    out.mkdir(parents=True, exist_ok=True)
    reports = []
    for name, size in (("anny-body", 64), ("anny-body-lite", 64), ("anny-face", 128)):
        print(f"demo: {name}: loading the template (the first run builds anny's cache)")
        template = get_source(name).template()
        report = roundtrip(template.verts, template.faces, template.structure, size, name=name)
        ops = build_chart_operators(template.verts, template.faces, template.structure, size)
        png = out / f"{name}-charts.png"
        save_chart_png(ops.sample(template.verts), png, per_chart=True)
        report["charts_png"] = str(png)
        reports.append(report)
        print(
            f"demo: {name}: {report['n_verts']} vertices, {report['n_charts']} charts at"
            f" {size}^2: mean {report['mean_mm']:.2f} mm, median {report['median_mm']:.2f},"
            f" p99 {report['p99_mm']:.1f}, max {report['max_mm']:.1f};"
            f" flips {report['flipped_triangles']}; {report['seconds']:.1f} s"
        )
    with atomic_path(out / "roundtrip.json") as tmp:
        tmp.write_text(json.dumps(reports, indent=2))
    print(f"demo: wrote {out / 'roundtrip.json'} and the chart pictures in {out}/")
    return reports


def run_generation_demo(out: Path = OUT, models: Path = MODELS) -> list[Path]:
    """Sweeps of the shipped models that exist: 7 values of r from -1 to 1 for 3 codes z.

    Returns:
        The output folders written (empty when no shipped model exists).
    """
    from rank3dgan.apps.generate import generate

    written = []
    for file, attributes, name in SHIPPED:
        checkpoint = models / file
        if not checkpoint.is_file():
            print(f"demo: {checkpoint} is not trained yet; skipping its sweeps")
            continue
        if attributes == EACH:
            written.append(_each_slider(checkpoint, out / name))
            continue
        plane = len(attributes) == 2
        result = generate(
            checkpoint,
            out / name,
            attributes=attributes,
            steps=5 if plane else 7,
            seed=0,
            count=1 if plane else 3,
            overwrite=True,
        )
        print(
            f"demo: {' x '.join(attributes)} {'plane' if plane else 'sweep'} of"
            f" {checkpoint.name}: {len(result.files)} OBJ meshes, {result.grid} and"
            f" {result.latents}"
        )
        written.append(result.out)
    return written


def _each_slider(checkpoint: Path, out: Path) -> Path:
    """One sweep per slider of a model (7 values of r, one code z, the other sliders at 0)
    under ``out/<attribute>/``, and ``out/sweeps.png``: their pictures one above the other,
    labelled with the slider's name."""
    from PIL import Image, ImageDraw

    from rank3dgan.apps.generate import generate
    from rank3dgan.atomic import atomic_path
    from rank3dgan.trained.model import load_checkpoint

    attributes = load_checkpoint(checkpoint).attribute_names
    rows = []
    for attribute in attributes:
        result = generate(
            checkpoint, out / attribute, attributes=(attribute,), steps=7, seed=0, overwrite=True
        )
        with Image.open(result.grid) as grid:
            row = Image.new("RGB", (grid.width, grid.height + 18), "white")
            row.paste(grid.convert("RGB"), (0, 18))
        ImageDraw.Draw(row).text((4, 3), f"{attribute}: r = -1 ... +1", fill="black")
        rows.append(row)
    sheet = Image.new("RGB", (max(r.width for r in rows), sum(r.height for r in rows)), "white")
    top = 0
    for row in rows:
        sheet.paste(row, (0, top))
        top += row.height
    with atomic_path(out / "sweeps.png") as tmp:
        sheet.save(tmp)
    print(
        f"demo: {len(attributes)} sweeps of {checkpoint.name} ({', '.join(attributes)}):"
        f" {out / 'sweeps.png'}"
    )
    return out


def run_train_demo(
    out: Path = Path("out/demo-train"),
    steps: int | None = None,
    meshes: int = 3000,
    pairs: int = 3000,
    overrides: dict | None = None,
) -> Path:
    """Prepare the body-weight-cpu card's data, train its preset from scratch, generate from it.

    Reuses ``OUT/data`` when it exists and resumes ``OUT/run`` when it holds a checkpoint;
    ``overrides`` are ``--set`` config fields (tests shrink the run with them).

    Returns:
        The folder with the generated weight sweep.
    """
    from rank3dgan.apps.generate import generate
    from rank3dgan.data import load_dataset, prepare_dataset
    from rank3dgan.training import train

    data, run = out / "data", out / "run"
    if (data / "dataset.json").is_file():
        print(f"demo-train: using the dataset in {data}")
        load_dataset(data)
    else:
        print(f"demo-train: preparing {meshes} anny-body-lite meshes and {pairs} pairs in {data}")
        prepare_dataset(
            "anny-body-lite", data, n_meshes=meshes, n_pairs=pairs, attributes=("weight",), seed=0
        )
    resume = (run / "checkpoint-last.pt").is_file()
    print(f"demo-train: training {PRESET} in {run}{' (resuming)' if resume else ''}")
    checkpoint = train(
        PRESET, data, run, steps=steps, resume=resume, overrides=overrides, progress=True
    )
    result = generate(
        checkpoint, out / "weight", attributes=("weight",), steps=7, count=3, overwrite=True
    )
    print(f"demo-train: weight sweep: {len(result.files)} OBJ meshes, {result.grid}")
    return result.out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rank3dgan.demo", description=__doc__)
    parser.add_argument("--train", action="store_true", help=f"prepare, train {PRESET}, generate")
    parser.add_argument("--steps", type=int, help="with --train: GAN steps (preset's default)")
    args = parser.parse_args(argv)
    if args.train:
        run_train_demo(steps=args.steps)
        return 0
    if not run_generation_demo():
        print(
            "demo: the shipped models (models/body-weight-cpu.pt, models/face-happy-cpu.pt) are"
            " not trained yet, so this runs the geometry round trip instead; `make demo-train`"
            " trains a model from scratch"
        )
        run_roundtrip_demo()
    return 0


if __name__ == "__main__":
    sys.exit(main())
