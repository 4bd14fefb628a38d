"""Benchmark the viewer: server-side time of one slider update (G(z, r) + lift + sending the
vertices to the page's scene), the mesh upload (read, check, encode) and the plane grid.

Prints one JSON object. With ``--checkpoint`` it times that model; without, a cpu-body preset
model at its full size trained for one step on a small anny-body-lite dataset in a temporary
folder (the same cost per update as a fully trained one).

    .venv/bin/python benchmarks/viewer.py [--checkpoint RUN/checkpoint-last.pt] [--updates 50]
        [--threads N]
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from common import make_parser


def fresh_checkpoint(folder: Path) -> Path:
    """The cpu-body preset (full widths), one GAN step on 16 meshes, ranking weight."""
    from rank3dgan.data import prepare_dataset
    from rank3dgan.training import train

    data = prepare_dataset("anny-body-lite", folder / "data", n_meshes=16, n_pairs=16, seed=0)
    quick = dict(batch_size=4, pair_batch_size=2, encoder_steps=1, eval_every=100,
                 sample_every=0, checkpoint_every=100, sample_count=1, sweep_points=2)  # fmt: skip
    return train("cpu-body", data.path, folder / "run", steps=1, overrides=quick)


def summary(times_ms: list[float]) -> dict:
    values = np.asarray(times_ms)
    return {"median_ms": float(np.median(values)), "p90_ms": float(np.percentile(values, 90)),
            "max_ms": float(values.max()), "count": len(values)}  # fmt: skip


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--checkpoint", help="a trained checkpoint (default: fresh cpu-body)")
    parser.add_argument("--updates", type=int, default=50, help="slider updates timed (50)")
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: torch's)")
    args = parser.parse_args()
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    from rank3dgan.viewer.app import _show, start_viewer

    with tempfile.TemporaryDirectory(prefix="bench-viewer-") as folder:
        checkpoint = args.checkpoint or fresh_checkpoint(Path(folder))
        app = start_viewer(checkpoint, port=0)
        try:
            state = app.state
            name = state.attribute_names[0] if state.attribute_names else None
            values = np.linspace(-1, 1, args.updates + 2)
            generate_ms = []
            for k, value in enumerate(values):  # what the slider callback does
                started = time.perf_counter()
                if name is None:
                    state.set_seed(k + 1)
                else:
                    state.set_attribute(name, round(float(value), 6))
                _show(app, started)
                generate_ms.append(state.timing.generate_ms)
            update = summary(app.updates_ms[2:])  # the first two warm up
            generate = summary(generate_ms[2:])
            mesh_file = Path(folder) / "mesh.obj"
            mesh_file.write_bytes(state.export("obj")[1])
            started = time.perf_counter()
            state.load_mesh(mesh_file.read_bytes(), "mesh.obj")
            upload_ms = 1e3 * (time.perf_counter() - started)
            grid_ms = None
            if len(state.attribute_names) == 2:
                started = time.perf_counter()
                state.plane_grid()
                grid_ms = 1e3 * (time.perf_counter() - started)
            report = {
                "checkpoint": str(args.checkpoint or "fresh cpu-body preset, 1 step"),
                "vertices": int(len(state.verts)),
                "attributes": list(state.attribute_names),
                "slider_update": update,
                "generate_and_lift": generate,
                "target_ms": 50,
                "upload_encode_ms": upload_ms,
                "plane_grid_ms": grid_ms,
                "threads": torch.get_num_threads(),
                "cpu": platform.processor() or platform.machine(),
                "load_average": os.getloadavg()[0],
            }
        finally:
            app.stop()
    print(json.dumps(report))


if __name__ == "__main__":
    main()
