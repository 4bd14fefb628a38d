"""Round trip of the built-in anny body templates through their shipped chart structures.

Own flattening, bilinear lift, tau blend, exact cone vertices (no cone smoothing). Prints one
JSON object: per source, the rigidity rank and per (n, tau power) the error in mm, the flips
above the density threshold and the uncovered vertices.

    python benchmarks/anny_roundtrip.py --sources anny-body anny-body-lite --sizes 32 64 128
"""

from __future__ import annotations

import json

import numpy as np

from common import make_parser


def measure(source: str, sizes: list[int], powers: list[float], solver: str) -> dict:
    """Round-trip numbers of one source's template for every grid size and tau power."""
    from rank3dgan.charts.multichart import build_chart_operators
    from rank3dgan.charts.roundtrip import COVERAGE_DENSITY
    from rank3dgan.data import get_source

    t = get_source(source).template()
    rank, full = t.structure.rigidity_rank(t.verts)
    out = {"n_verts": len(t.verts), "n_charts": t.structure.n_charts, "rigidity_rank": [rank, full]}
    for n in sizes:
        for p in powers:
            ops = build_chart_operators(t.verts, t.faces, t.structure, n, solver, tau_power=p)
            error = np.linalg.norm(ops.reconstruct(ops.sample(t.verts)) - t.verts, axis=1) * 1e3
            out[f"n{n}_tau{p:g}"] = {
                "mean_mm": round(float(error.mean()), 3),
                "median_mm": round(float(np.median(error)), 3),
                "p99_mm": round(float(np.percentile(error, 99)), 2),
                "max_mm": round(float(error.max()), 2),
                "flips_dense": int(sum(f[0] for f in ops.flips)),
                "uncovered": int((ops.density.max(axis=0) < COVERAGE_DENSITY).sum()),
            }
    return out


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--sources", nargs="+", default=["anny-body", "anny-body-lite"])
    parser.add_argument("--sizes", nargs="+", type=int, default=[32, 64, 128])
    parser.add_argument("--tau-powers", nargs="+", type=float, default=[2.0, 3.0])
    parser.add_argument("--solver", default="auto", choices=("auto", "scipy", "cholmod"))
    args = parser.parse_args()
    res = {s: measure(s, args.sizes, args.tau_powers, args.solver) for s in args.sources}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
