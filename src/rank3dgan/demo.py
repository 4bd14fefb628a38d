"""``make demo``: the main job on the built-in data (the anny body model from PyPI).

Until shipped models exist, the demo runs the geometry core on the built-in anny bodies: it
flattens each template into its multi-chart tensor, writes a picture of the charts, and
prints the mesh -> charts -> mesh round-trip report (errors in mm).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

OUT = Path("out/demo")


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


def main() -> int:
    run_roundtrip_demo()
    return 0


if __name__ == "__main__":
    sys.exit(main())
