"""Benchmark dataset preparation and chart throughput from a dataset (docs/targets.md).

Prints one JSON object: seconds and peak RAM to prepare N meshes of a source, and how many
meshes per second become charts through the template's sampling operator W (numpy/scipy and
torch sparse on the CPU). ``--quick`` prepares 2,000 lite bodies instead of 15,000 bodies.

    .venv/bin/python benchmarks/prepare.py [--quick] [--source anny-body] [--meshes 15000]
"""

from __future__ import annotations

import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from common import machine, make_parser


def peak_rss_gb() -> float:
    """Peak resident memory of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def chart_throughput(ds, batch: int = 64, batches: int = 10) -> dict:
    """Meshes per second from the dataset to charts through W, on scipy and torch sparse."""
    import torch

    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.geometry.operators import apply_sampling
    from rank3dgan.geometry.torch_ops import sample_charts, to_torch_sparse

    ops = build_chart_operators(ds.template_verts, ds.faces, ds.structure, ds.chart_size)
    w32 = ops.sampling.astype(np.float32)
    ids = np.arange(min(len(ds), batch * batches))
    start = time.perf_counter()
    for b in range(0, len(ids), batch):
        apply_sampling(w32, np.asarray(ds.verts[ids[b : b + batch]]), ds.chart_size)
    numpy_rate = len(ids) / (time.perf_counter() - start)
    w_t = to_torch_sparse(w32)
    verts = torch.from_numpy(np.asarray(ds.verts[ids]))
    start = time.perf_counter()
    for b in range(0, len(ids), batch):
        sample_charts(w_t, verts[b : b + batch], ds.chart_size)
    torch_rate = len(ids) / (time.perf_counter() - start)
    return {"meshes_per_s_scipy": numpy_rate, "meshes_per_s_torch_cpu": torch_rate, "batch": batch}


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--quick", action="store_true", help="2,000 lite bodies")
    parser.add_argument("--source", default=None, help="source (anny-body)")
    parser.add_argument("--meshes", type=int, default=None, help="N (15000)")
    parser.add_argument("--pairs", type=int, default=5000, help="P (5000)")
    args = parser.parse_args()
    from rank3dgan.data import prepare_dataset

    source = args.source or ("anny-body-lite" if args.quick else "anny-body")
    meshes = args.meshes or (2000 if args.quick else 15000)
    with tempfile.TemporaryDirectory(dir=Path.cwd()) as tmp:
        start = time.perf_counter()
        ds = prepare_dataset(source, Path(tmp) / "data", n_meshes=meshes, n_pairs=args.pairs)
        seconds = time.perf_counter() - start
        rss = peak_rss_gb()
        result = {
            "machine": machine(),
            "source": source,
            "meshes": meshes,
            "pairs": args.pairs,
            "prepare_seconds": seconds,
            "prepare_peak_rss_gb": rss,
            "targets": {"prepare_seconds": 300, "prepare_peak_rss_gb": 4.0},
            "dataset_mb": sum(p.stat().st_size for p in ds.path.iterdir()) / 1e6,
            **chart_throughput(ds),
        }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
