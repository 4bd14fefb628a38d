"""Realism and diversity of random samples, one JSON row per system (the distribution issue).

    python benchmarks/diversity.py --data data/lite3000 --system gan=RUN/checkpoint-last.pt \\
        --system linear=runs/linear/checkpoint-last.pt [--label "ablation row"] [--append]

Per system: ``distribution_report`` (300 random samples and 300 other real meshes against 300
held-out meshes: COV, MMD, 1-NNA, mean nearest distance; per-vertex for template-topology
systems, Chamfer otherwise) and, for ranked template-topology systems, each slider's effect
on its measure (volume for weight; ``slider_effect``), its ends against the real 2nd-98th
percentiles, height leakage, and the per-vertex nearest-real ratio of the sweep meshes and of
the sweep ends (16 codes x 7 values of r, the other attributes at 0). With
``--append`` the rows go to ``benchmarks/results/diversity.jsonl`` (what
``benchmarks/results/diversity.md`` is written from).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def load_system(path: str):  # noqa: ANN201
    """A Rank3DGAN checkpoint (calibrated) or a baseline checkpoint."""
    from rank3dgan.baselines import load_system as load_either

    return load_either(path)


def template_control(model, dataset, sweeps: int = 16, steps: int = 7, seed: int = 0) -> dict:
    """Per attribute: effect, ends, height leakage and per-vertex nearest-real ratios of sweeps."""
    import numpy as np
    import torch

    from rank3dgan.evaluation.distribution import mesh_distances
    from rank3dgan.evaluation.estimators import RidgeEstimator
    from rank3dgan.evaluation.measures import MEASURE_OF, mesh_measures, slider_effect
    from rank3dgan.evaluation.systems import as_system

    system = as_system(model)
    rng = np.random.default_rng(seed)
    train = np.flatnonzero(dataset.mesh_split == 0)
    train = np.sort(rng.choice(train, min(1000, len(train)), replace=False))
    holdout = np.flatnonzero(dataset.mesh_split == 1)
    real = np.asarray(dataset.verts[train], np.float32)
    held = np.asarray(dataset.verts[holdout], np.float32)
    faces = np.asarray(dataset.faces)
    closed = dataset.structure.kind == "sphere"
    up = 2
    lm = dict(zip(dataset.structure.landmark_names, dataset.structure.landmarks, strict=True))
    real_m = mesh_measures(real, faces, closed, up, landmarks=lm)
    names = list(dataset.attribute_names)
    truth = np.asarray(dataset.attributes)[train]  # (T, A)
    ridge = RidgeEstimator.fit(real, truth, tuple(names))
    for q, a in enumerate(names):
        real_m[f"ridge {a}"] = ridge.predict(real)[:, q]
    unit = float(mesh_distances(held, real).min(axis=1).mean())
    z = system.sample_latents(sweeps, seed=seed)
    r_values = torch.linspace(-1, 1, steps)
    out = {}
    for q, a in enumerate(system.attribute_names):
        r = torch.zeros(sweeps * steps, len(system.attribute_names))
        r[:, q] = r_values.repeat(sweeps)
        meshes = system.mesh_list(z.repeat_interleave(steps, 0), r.to(z.device))
        v = np.stack([m[0] for m in meshes]).astype(np.float32)  # (M * S, V, 3)
        gen = mesh_measures(v, faces, closed, up, landmarks=lm)
        pred = ridge.predict(v)
        for p, b in enumerate(names):
            gen[f"ridge {b}"] = pred[:, p]
        measure = MEASURE_OF.get(a) if MEASURE_OF.get(a) in gen else f"ridge {a}"
        shaped = {k: g.reshape(sweeps, steps) for k, g in gen.items()}
        effect = slider_effect(
            shaped[measure],
            {k: x for k, x in shaped.items() if k != measure},
            real_m[measure],
            {k: x for k, x in real_m.items() if k != measure},
            truth[:, q],
        )
        near = mesh_distances(v, real).min(axis=1).reshape(sweeps, steps)
        out[a] = {
            "measure": measure,
            "effect_sd": effect["effect_sd"],
            "ends_inside": effect["ends"]["inside"],
            "ends": effect["ends"],
            "height_leakage": effect["leakage"].get("height", {}).get("leakage"),
            "leakage": {k: x["leakage"] for k, x in effect["leakage"].items()},
            "leakage_detail": effect["leakage"],
            "nearest_ratio_sweep": float(near.mean() / unit),
            "nearest_ratio_ends": float(near[:, [0, -1]].mean() / unit),
            "holdout_nearest_mm": unit,
            "sweeps": sweeps,
        }
    return out


def row(name: str, path: str, dataset, samples: int, control: bool, fcn=None,
        sweeps: int = 16) -> dict:  # fmt: skip
    from rank3dgan.evaluation.sample_distribution import distribution_report

    model = load_system(path)
    t = time.perf_counter()
    out = {"system": name, "checkpoint": path, "step": int(getattr(model, "step", 0))}
    out["distribution"] = distribution_report(model, dataset, samples=samples, fcn=fcn)
    template = out["distribution"]["distance"] == "per-vertex"
    if control and model.attribute_names and template:
        out["control"] = template_control(model, dataset, sweeps=sweeps)
    out["seconds"] = time.perf_counter() - t
    return out


def _f(x, spec: str = ".2f") -> str:  # noqa: ANN001
    return "–" if x is None else format(x, spec)


def table(rows: list[dict]) -> str:
    """Markdown tables of diversity.jsonl: one per dataset, a row per (label, system) in the
    order they came, and the dataset's real-vs-real ceiling last."""
    head = ["row", "system", "step", "COV", "1-NNA", "MMD mm", "nearest held-out mm"]
    head += ["effect SD", "ends inside", "height leak", "sweep nearest ×", "ends nearest ×"]
    head += ["mean-FID"]
    out = []
    for data in dict.fromkeys(r["data"] for r in rows):
        mine = [r for r in rows if r["data"] == data]
        out += [f"### {data}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in mine:
            g = r["distribution"]["generated"]
            c = next(iter(r.get("control", {}).values()), {})
            cells = [r.get("label", ""), r["system"], str(r["step"]), _f(g["cov"]),
                     _f(g["one_nna"]), _f(g["mmd_mm"], ".1f"), _f(g["nearest_mm"], ".1f"),
                     _f(c.get("effect_sd"), "+.2f"), str(c.get("ends_inside", "–")),
                     _f(c.get("height_leakage")), _f(c.get("nearest_ratio_sweep")),
                     _f(c.get("nearest_ratio_ends"))]  # fmt: skip
            fid = (r["distribution"].get("mean_fid") or {}).get("generated")
            cells.append(_f(fid, ".4f"))
            out.append("| " + " | ".join(cells) + " |")
        real = mine[0]["distribution"]["real"]
        cells = ["ceiling", "real vs real", "", _f(real["cov"]), _f(real["one_nna"])]
        cells += [_f(real["mmd_mm"], ".1f"), _f(real["nearest_mm"], ".1f")] + [""] * 5
        floors = [r["distribution"]["mean_fid"]["real"] for r in mine
                  if r["distribution"].get("mean_fid")]  # fmt: skip
        cells.append(_f(floors[0], ".4f") if floors else "")
        out += ["| " + " | ".join(cells) + " |", ""]
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", help="dataset directory")
    parser.add_argument("--system", action="append", default=[], metavar="NAME=CKPT")
    parser.add_argument("--table", action="store_true", help="print diversity.jsonl as markdown")
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--label", default="", help="stored with each row (e.g. the recipe)")
    parser.add_argument("--no-control", action="store_true", help="distribution only")
    parser.add_argument("--fcn", help="chart FCN of the dataset: adds the samples' mean-FID")
    parser.add_argument("--append", action="store_true", help="append to diversity.jsonl")
    args = parser.parse_args()
    if args.table:
        lines = (RESULTS / "diversity.jsonl").read_text().splitlines()
        print(table([json.loads(x) for x in lines if x.strip()]))
        return
    from rank3dgan.data import load_dataset

    dataset = load_dataset(args.data)
    fcn = None
    if args.fcn:
        from rank3dgan.evaluation.fcn import load_fcn

        fcn = load_fcn(args.fcn)
    for item in args.system:
        name, _, path = item.partition("=")
        result = {"label": args.label, "data": args.data,
                  **row(name, path, dataset, args.samples, not args.no_control, fcn)}  # fmt: skip
        print(json.dumps(result))
        if args.append:
            with open(RESULTS / "diversity.jsonl", "a") as f:
                f.write(json.dumps(result) + "\n")


if __name__ == "__main__":
    main()
