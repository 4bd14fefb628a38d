"""Realism and diversity of random samples, one JSON row per system.

    python benchmarks/diversity.py --data data/lite3000 --system gan=RUN/checkpoint-last.pt \\
        --system linear=runs/linear/checkpoint-last.pt [--label "ablation row"] [--append]
    python benchmarks/diversity.py --table
    python benchmarks/diversity.py starts --data data/lite3000 [--starts gaussian conditional:10]
    python benchmarks/diversity.py slices --checkpoint models/face-age-gender-cpu.pt \\
        --data data/face-ag [--latents 16 --steps 7 --hold -0.1 0.1]

Per system: ``distribution_report`` (300 random samples and 300 other real meshes against 300
held-out meshes: COV, MMD, 1-NNA, mean nearest distance; per-vertex for template-topology
systems, Chamfer otherwise) and, for ranked template-topology systems, each slider's effect
on its measure (volume for weight; ``slider_effect``), its ends against the real 2nd-98th
percentiles, height leakage, and the per-vertex nearest-real ratio of the sweep meshes and of
the sweep ends (16 codes x 7 values of r, the other attributes at 0). With
``--append`` the rows go to ``benchmarks/results/diversity.jsonl`` (what
``benchmarks/results/diversity.md`` is written from).

``starts``: where G starts before any training, for each ``latent_start``
(``rank3dgan.models.latent_start``) fitted to the training meshes' 64 whitened PCA
coefficients as ``rank3dgan train`` fits it. It draws ``--samples`` meshes of the start alone
(G's MLP at zero; for ``conditional:N``, fitted on ``--attributes``' scores, each draw at its
own uniform r in [-1, 1] as ``generate --random-r`` draws) and prints one JSON line per start:
COV, 1-NNA and MMD against as many held-out meshes, and the mean / median / 95th-percentile
distance to the nearest of 1,000 training meshes over the held-out meshes' own (per-vertex).

``slices``: where a several-attribute model's sweeps leave the data. ``evaluate`` sweeps one
slider with the others at r = 0, their median; this asks whether that slice is sparse in the
real data or the model's own failure, and prints one JSON object:

- ``real``: per attribute, the held-out meshes' distance to the nearest of 1,000 training
  meshes over the mean held-out distance (the unit), by quintile of that attribute's true
  value, and for the held-out meshes whose other attributes lie within 0.15 of their median
  quantile (the slice ``evaluate``'s sweeps hold);
- ``model``: per attribute, the sweep's mean nearest-real ratio (and its ends') with the
  other sliders at 0 (``evaluate``'s sweep), at a uniform random r per latent, held along
  the sweep (a random sample's slider moved), and at each ``--hold`` value.

Per-vertex distances; one thread.
"""

from __future__ import annotations

import argparse
import json
import time

from common import (
    RESULTS,
    add_data,
    add_rows,
    add_systems,
    append_row,
    cell,
    load_fcn,
    load_system,
    make_parser,
    read_rows,
    table_head,
    table_row,
)

FILE = RESULTS / "diversity.jsonl"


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


def table(rows: list[dict]) -> str:
    """Markdown tables of diversity.jsonl: one per dataset, a row per (label, system) in the
    order they came, and the dataset's real-vs-real ceiling last."""
    head = ["row", "system", "step", "COV", "1-NNA", "MMD mm", "nearest held-out mm"]
    head += ["effect SD", "ends inside", "height leak", "sweep nearest ×", "ends nearest ×"]
    head += ["mean-FID"]
    out = []
    for data in dict.fromkeys(r["data"] for r in rows):
        mine = [r for r in rows if r["data"] == data]
        out += [f"### {data}", "", *table_head(head)]
        for r in mine:
            g = r["distribution"]["generated"]
            c = next(iter(r.get("control", {}).values()), {})
            cells = [r.get("label", ""), r["system"], str(r["step"]), cell(g["cov"]),
                     cell(g["one_nna"]), cell(g["mmd_mm"], ".1f"), cell(g["nearest_mm"], ".1f"),
                     cell(c.get("effect_sd"), "+.2f"), str(c.get("ends_inside", "–")),
                     cell(c.get("height_leakage")), cell(c.get("nearest_ratio_sweep")),
                     cell(c.get("nearest_ratio_ends"))]  # fmt: skip
            fid = (r["distribution"].get("mean_fid") or {}).get("generated")
            cells.append(cell(fid, ".4f"))
            out.append(table_row(cells))
        real = mine[0]["distribution"]["real"]
        cells = ["ceiling", "real vs real", "", cell(real["cov"]), cell(real["one_nna"])]
        cells += [cell(real["mmd_mm"], ".1f"), cell(real["nearest_mm"], ".1f")] + [""] * 5
        floors = [r["distribution"]["mean_fid"]["real"] for r in mine
                  if r["distribution"].get("mean_fid")]  # fmt: skip
        cells.append(cell(floors[0], ".4f") if floors else "")
        out += [table_row(cells), ""]
    return "\n".join(out)


def starts(args: argparse.Namespace) -> None:
    """One JSON line per latent start: its draws against held-out and training meshes."""
    import numpy as np
    import torch

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.distribution import mesh_distances
    from rank3dgan.evaluation.sample_distribution import set_metrics
    from rank3dgan.models.basis import LinearBasis
    from rank3dgan.models.latent_start import LatentStart, parse_start
    from rank3dgan.training.slider import dataset_scorer

    dataset = load_dataset(args.data)
    rng = np.random.default_rng(0)
    train = np.flatnonzero(dataset.mesh_split == 0)
    held_idx = np.flatnonzero(dataset.mesh_split == 1)
    verts = torch.as_tensor(np.asarray(dataset.verts[train], np.float32))
    basis = LinearBasis.fit(verts, min(64, len(train) - 1))
    values = basis.coefficients(verts)  # (N, K)
    n = min(args.samples, len(held_idx))
    held = np.asarray(dataset.verts[np.sort(rng.choice(held_idx, n, replace=False))], np.float32)
    ref = np.asarray(dataset.verts[np.sort(rng.choice(train, 1000, replace=False))], np.float32)
    unit = float(mesh_distances(held, ref).min(axis=1).mean())
    d_hh = mesh_distances(held, held)
    z = torch.randn(n, basis.size + 1, generator=torch.Generator().manual_seed(0))
    attributes = tuple(args.attributes or dataset.attribute_names)
    r = torch.rand(n, len(attributes), generator=torch.Generator().manual_seed(1)) * 2 - 1
    scores = None
    for kind in args.starts:
        conditional = parse_start(kind)[0] == "conditional"
        if conditional:
            if scores is None:
                scores = dataset_scorer(dataset, attributes).score(verts)  # (N, A)
            start = LatentStart(kind, basis.size, len(attributes))
            start.fit(values, seed=0, scores=scores)
        else:
            start = LatentStart(kind, basis.size).fit(values, seed=0)
        with torch.no_grad():
            gen = basis.meshes(start(z, r)).numpy()
        m = set_metrics(mesh_distances(gen, gen), mesh_distances(gen, held), d_hh)
        near = mesh_distances(gen, ref).min(axis=1) / unit
        print(json.dumps({
            "data": args.data, "start": kind, "samples": n,
            "attributes": list(attributes) if conditional else [], "cov": m["cov"],
            "one_nna": m["one_nna"], "mmd_mm": m["mmd_mm"],
            "nearest_ratio_mean": float(near.mean()),
            "nearest_ratio_median": float(np.median(near)),
            "nearest_ratio_p95": float(np.quantile(near, 0.95)),
        }))  # fmt: skip


def slices(args: argparse.Namespace) -> None:
    """One JSON object: real meshes' nearest-real ratios by slice, and the model's sweeps'."""
    import numpy as np
    import torch

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.distribution import mesh_distances

    ds = load_dataset(args.data)
    rng = np.random.default_rng(args.seed)
    train = np.flatnonzero(ds.mesh_split == 0)
    held = np.sort(rng.choice(np.flatnonzero(ds.mesh_split == 1), 300, replace=False))
    ref = np.asarray(ds.verts[np.sort(rng.choice(train, 1000, replace=False))], np.float32)
    held_near = mesh_distances(np.asarray(ds.verts[held], np.float32), ref).min(axis=1)
    unit = float(held_near.mean())
    names = list(ds.attribute_names)
    truth = np.asarray(ds.attributes)[held]  # (300, A)
    # each attribute's quantile ranks over the held-out meshes, in [0, 1]
    q = np.argsort(np.argsort(truth, axis=0, kind="stable"), axis=0, kind="stable") / (
        len(held) - 1
    )
    real = {}
    for a, name in enumerate(names):
        quintiles = [held_near[(q[:, a] >= lo) & (q[:, a] < lo + 0.2 + 1e-9)] for lo in
                     np.arange(0.0, 1.0, 0.2)]  # fmt: skip
        others = [b for b in range(len(names)) if b != a]
        at_median = np.abs(q[:, others] - 0.5).max(axis=1) < 0.15 if others else np.ones(300, bool)
        real[name] = {
            "by_quintile": [round(float(x.mean() / unit), 3) for x in quintiles],
            "others_at_median": round(float(held_near[at_median].mean() / unit), 3),
            "meshes_at_median": int(at_median.sum()),
        }

    model = load_system(args.checkpoint)
    m, k = args.latents, args.steps
    z = model.sample_latents(m, seed=args.seed + 1)
    zz = z.repeat_interleave(k, 0)
    sweep_r = torch.linspace(-1.0, 1.0, k).repeat(m)
    out = {}
    for mode in ("median", "random", *args.hold):
        g = torch.Generator().manual_seed(args.seed + 5)
        for a, name in enumerate(model.attribute_names):
            if mode == "median":
                r = torch.zeros(m * k, model.num_attributes)
            elif isinstance(mode, float):
                r = torch.full((m * k, model.num_attributes), mode)
            else:
                r = torch.rand(m, model.num_attributes, generator=g) * 2 - 1
                r = r.repeat_interleave(k, 0)
            r[:, a] = sweep_r
            with torch.no_grad():
                meshes = model.meshes(zz.to(model.device), r.to(model.device)).cpu().numpy()
            near = mesh_distances(meshes, ref).min(axis=1).reshape(m, k) / unit
            key = f"others_at_{mode:+.2f}" if isinstance(mode, float) else f"others_{mode}"
            out.setdefault(name, {})[key] = {
                "sweep": round(float(near.mean()), 3),
                "ends": round(float(near[:, [0, -1]].mean()), 3),
            }
    print(json.dumps({"checkpoint": args.checkpoint, "data": args.data, "real": real,
                      "model": out}))  # fmt: skip


def main() -> None:
    parser = make_parser(__doc__)
    add_data(parser)
    add_systems(parser)
    parser.add_argument("--samples", type=int, default=300)
    add_rows(parser, FILE.name)
    parser.add_argument("--no-control", action="store_true", help="distribution only")
    parser.add_argument("--fcn", help="chart FCN of the dataset: adds the samples' mean-FID")
    sub = parser.add_subparsers(dest="part", metavar="{starts,slices}")
    about = "where G starts, before any training, for each latent_start"
    s = sub.add_parser("starts", help=about, description=about)
    add_data(s, required=True)
    s.add_argument("--samples", type=int, default=300)
    s.add_argument("--starts", nargs="+", default=["gaussian", "marginals", "conditional:10"])
    s.add_argument(
        "--attributes", nargs="+", default=None,
        help="the conditional start's attributes (default: all of the dataset's)",
    )  # fmt: skip
    about = "where a several-attribute model's sweeps leave the data"
    c = sub.add_parser("slices", help=about, description=about)
    c.add_argument("--checkpoint", required=True)
    add_data(c, required=True)
    c.add_argument("--latents", type=int, default=16)
    c.add_argument("--steps", type=int, default=7)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument(
        "--hold", type=float, nargs="*", default=[],
        help="also sweep with the other sliders held at each of these r (e.g. -0.1 0.1)",
    )  # fmt: skip
    args = parser.parse_args()
    if args.part is not None:
        import torch

        torch.set_num_threads(1)
        {"starts": starts, "slices": slices}[args.part](args)
        return
    if args.table:
        print(table(read_rows(FILE)))
        return
    from rank3dgan.data import load_dataset

    dataset = load_dataset(args.data)
    fcn = load_fcn(args.fcn)
    for name, path in args.system:
        result = {"label": args.label, "data": args.data,
                  **row(name, path, dataset, args.samples, not args.no_control, fcn)}  # fmt: skip
        print(json.dumps(result))
        if args.append:
            append_row(FILE, result)


if __name__ == "__main__":
    main()
