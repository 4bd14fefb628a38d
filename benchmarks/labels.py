"""Sliders from people's answers, with a simulated labeller standing in for the people.

Two parts, each printing one JSON object (``--append`` adds it to
``benchmarks/results/labels.jsonl``):

``curve``: the labelling scorer's Spearman with the hidden parameter on the held-out meshes,
against the number of answers, for active and random pair choice, at several flip rates and
seeds. The simulated labeller answers through `LabelSession`, as the page's server does. It also
times `LabelSession.answer` (append + sync + refit + next pair), the server-side delay between
an answer and the next pair::

    python benchmarks/labels.py curve --data data/labels-lite --hidden muscle \\
        [--counts 25 50 100 200 400 800] [--flips 0 0.15 0.3] [--seeds 3]

``sliders``: systems trained on a dataset whose attribute came from answers (``rank3dgan
pairs add``), judged on the hidden parameter the answers came from: a ridge estimate of it
fitted on real meshes is the slider's measure; its effect, its leakage into height and volume
beside the real slopes and the per-vertex nearest-real ratio of sweeps and random samples
(``benchmarks/diversity.py``'s `template_control` and ``distribution_report``), and a picture
of each system's sweeps::

    python benchmarks/labels.py sliders --data data/labels-athletic --hidden muscle \\
        --system gan=runs/athletic-gan/checkpoint-last.pt --system gmm=runs/athletic-gmm/model.pt
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from common import (
    RESULTS,
    add_data,
    add_rows,
    add_systems,
    append_row,
    command_line,
    load_system,
    make_parser,
)


def curve(args: argparse.Namespace) -> dict:
    from rank3dgan.labels import LabelSession, SimulatedLabeller, hidden_values
    from rank3dgan.labels.scorer import spearman

    rows = []
    answer_ms: list[float] = []
    for flip in args.flips:
        for strategy in ("active", "random"):
            for seed in range(args.seeds):
                with tempfile.TemporaryDirectory() as tmp:
                    session = LabelSession(
                        args.data, "hidden", Path(tmp) / "a.csv", strategy=strategy, seed=seed
                    )
                    values = hidden_values(session.dataset, args.hidden)
                    held = np.flatnonzero(session.dataset.mesh_split == 1)
                    done, row = 0, {"flip": flip, "strategy": strategy, "seed": seed}
                    for count in args.counts:
                        labeller = SimulatedLabeller(values, flip=flip, seed=seed * 7919 + count)
                        t = time.perf_counter()
                        labeller.run(session, count - done)
                        answer_ms.append(1000 * (time.perf_counter() - t) / (count - done))
                        done = count
                        row[str(count)] = spearman(session.scores()[held], values[held])
                    session.close()
                rows.append(row)
    summary = {}
    for flip in args.flips:
        for strategy in ("active", "random"):
            mine = [r for r in rows if r["flip"] == flip and r["strategy"] == strategy]
            summary[f"{strategy} {flip:g}"] = {
                str(c): {
                    "mean": float(np.mean([r[str(c)] for r in mine])),
                    "min": float(np.min([r[str(c)] for r in mine])),
                }
                for c in args.counts
            }
    return {
        "part": "curve",
        "data": args.data,
        "hidden": args.hidden,
        "counts": args.counts,
        "rows": rows,
        "summary": summary,
        "answer_ms_mean": float(np.mean(answer_ms)),
        "machine": platform.machine(),
    }


def latency(args: argparse.Namespace) -> dict:
    """Milliseconds from posting an answer to having the next pair and both its pictures, over
    HTTP against `start_label_server` on this machine, the pictures fetched in parallel."""
    import concurrent.futures
    import urllib.request

    from rank3dgan.labels import LabelSession, hidden_values
    from rank3dgan.labels.server import start_label_server

    def post(url: str, body: dict) -> dict:
        data = json.dumps(body).encode()
        req = urllib.request.Request(url, data, {"Content-Type": "application/json"})
        with urllib.request.urlopen(req) as r:
            return json.loads(r.read())

    def get(url: str) -> bytes:
        with urllib.request.urlopen(url) as r:
            return r.read()

    with tempfile.TemporaryDirectory() as tmp:
        session = LabelSession(args.data, "hidden", Path(tmp) / "a.csv", strategy=args.strategy)
        values = hidden_values(session.dataset, args.hidden)
        server = start_label_server(session)
        threading_pool = concurrent.futures.ThreadPoolExecutor(2)
        try:
            url = server.url.rstrip("/")
            who = json.loads(get(f"{url}/api/labeller"))["labeller"]
            q = json.loads(get(f"{url}/api/next?labeller={who}"))
            answer_ms, pictures_ms, total_ms = [], [], []
            for _ in range(args.answers):
                said = "left" if values[q["left"]] > values[q["right"]] else "right"
                t0 = time.perf_counter()
                q = post(f"{url}/api/answer", {"labeller": who, "pair": q["pair"], "answer": said})
                t1 = time.perf_counter()
                pics = [f"{url}/mesh/{q[side]}.png?az=0" for side in ("left", "right")]
                list(threading_pool.map(get, pics))
                t2 = time.perf_counter()
                answer_ms.append(1000 * (t1 - t0))
                pictures_ms.append(1000 * (t2 - t1))
                total_ms.append(1000 * (t2 - t0))
                time.sleep(args.think)  # the person looks at the pair before answering
        finally:
            threading_pool.shutdown()
            server.stop()
            session.close()

    def stats(x: list[float]) -> dict:
        a = np.asarray(x)
        return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
                "max": float(a.max())}  # fmt: skip

    return {
        "part": "latency",
        "data": args.data,
        "meshes": len(values),
        "strategy": args.strategy,
        "answers": args.answers,
        "think_s": args.think,
        "answer_to_next_pair_ms": stats(answer_ms),
        "both_pictures_ms": stats(pictures_ms),
        "answer_to_pictures_ms": stats(total_ms),
    }


def sliders(args: argparse.Namespace) -> dict:
    from diversity import template_control
    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.sample_distribution import distribution_report
    from rank3dgan.labels import hidden_values

    dataset = load_dataset(args.data)
    labelled = [a for a in dataset.attribute_names if a in dataset.meta.get("labelled", {})]
    if not labelled:
        raise SystemExit(f"{args.data}: no attribute made by `rank3dgan pairs add`")
    # Judge on the hidden quantity the answers came from: it stands in the labelled
    # attribute's (otherwise unknown, NaN) ground-truth column, for measuring only.
    truth = np.asarray(dataset.attributes, np.float32).copy()
    hidden = hidden_values(dataset, args.hidden)
    for a in labelled:
        truth[:, dataset.attribute_names.index(a)] = hidden
    out = {"part": "sliders", "data": args.data, "hidden": args.hidden, "systems": {}}
    for name, path in args.system:
        model = load_system(path)
        # the system's attributes in its own order (template_control indexes truth by it)
        names = list(model.attribute_names)
        columns = [dataset.attribute_names.index(a) for a in names]
        judged = dataclasses.replace(
            dataset, attributes=truth[:, columns], meta={**dataset.meta, "attribute_names": names}
        )
        t = time.perf_counter()
        report = distribution_report(model, judged, samples=args.samples)
        control = template_control(model, judged, sweeps=args.sweeps)
        out["systems"][name] = {
            "checkpoint": path,
            "distribution": report,
            "control": control,
            "seconds": time.perf_counter() - t,
        }
        if args.pictures:
            picture = sweep_picture(model, judged, Path(args.pictures) / f"labels_{name}.png")
            out["systems"][name]["picture"] = str(picture)
    return out


def sweep_picture(model, dataset, path: Path, rows: int = 3, steps: int = 5) -> Path:
    """Sweeps of the first attribute, r = -1 .. +1, for a few codes: one PNG."""
    import torch

    from rank3dgan.evaluation.systems import as_system
    from rank3dgan.render.grid import render_grid, save_png

    system = as_system(model)
    z = system.sample_latents(rows, seed=0)
    r = torch.zeros(rows * steps, len(system.attribute_names))
    r[:, 0] = torch.linspace(-1, 1, steps).repeat(rows)
    meshes = system.mesh_list(z.repeat_interleave(steps, 0), r.to(z.device))
    verts = np.stack([m[0] for m in meshes])  # (rows * steps, V, 3)
    labels = [f"r = {v:+.1f}" for v in np.linspace(-1, 1, steps)] * rows
    image = render_grid(verts, np.asarray(dataset.faces), rows=rows, cols=steps, labels=labels)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_png(image, path)


def main() -> None:
    parser = make_parser(__doc__)
    sub = parser.add_subparsers(dest="part", required=True)
    c = sub.add_parser("curve")
    add_data(c, required=True)
    c.add_argument("--hidden", default="muscle")
    c.add_argument("--counts", type=int, nargs="+", default=[25, 50, 100, 150, 200, 400, 800])
    c.add_argument("--flips", type=float, nargs="+", default=[0.0, 0.15, 0.3])
    c.add_argument("--seeds", type=int, default=3)
    t = sub.add_parser("latency")
    add_data(t, required=True)
    t.add_argument("--hidden", default="muscle")
    t.add_argument("--strategy", default="active")
    t.add_argument("--answers", type=int, default=200)
    t.add_argument("--think", type=float, default=1.0, help="seconds a person looks (1.0)")
    s = sub.add_parser("sliders")
    add_data(s, required=True)
    s.add_argument("--hidden", default="muscle")
    add_systems(s, required=True)
    s.add_argument("--samples", type=int, default=200)
    s.add_argument("--sweeps", type=int, default=16)
    s.add_argument("--pictures", help="folder for one sweep picture per system")
    for p in (c, t, s):
        add_rows(p, "labels.jsonl", table=False)
    args = parser.parse_args()
    result = {"curve": curve, "latency": latency, "sliders": sliders}[args.part](args)
    result["label"] = args.label
    result["command"] = command_line()
    print(json.dumps(result, default=float))
    if args.append:
        append_row(RESULTS / "labels.jsonl", result, default=float)


if __name__ == "__main__":
    main()
