"""What a run reports: JSON-lines and TensorBoard logs, a progress bar, r-sweep measurements and
sample renders. Optional dependencies (tqdm, tensorboard) degrade to nothing when missing.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor


class RunLog:
    """Appends one JSON object per record to ``RUN/log.jsonl`` and mirrors scalars to
    TensorBoard (``RUN/tensorboard``) when ``torch.utils.tensorboard`` imports.

    Args:
        run_dir: the run directory.
        total: steps of the phase, for the progress bar.
        initial: steps already done (after a resume).
        enabled: False on non-zero ranks (everything becomes a no-op).
        progress: show a tqdm progress bar (if tqdm is installed and stderr is a terminal
            or ``progress`` is forced True).
    """

    def __init__(
        self, run_dir: Path, total: int, initial: int = 0, enabled: bool = True, progress=None
    ) -> None:
        self.enabled = enabled
        self.path = run_dir / "log.jsonl"
        self.writer = None
        self.bar = None
        self.start = time.perf_counter()
        if not enabled:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(run_dir / "tensorboard"))
        except ImportError:  # tensorboard not installed: JSON lines only
            self.writer = None
        show = sys.stderr.isatty() if progress is None else progress
        if show:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=initial, dynamic_ncols=True, unit="step")
            except ImportError:
                self.bar = None

    def record(self, step: int, values: dict[str, Any]) -> None:
        """Write one record (scalars, lists or strings) for ``step``."""
        if not self.enabled:
            return
        clean = {k: _plain(v) for k, v in values.items()}
        entry = {"step": step, "time": round(time.perf_counter() - self.start, 3), **clean}
        with open(self.path, "a") as f:
            f.write(json.dumps(entry) + "\n")
        if self.writer is not None:
            for key, value in clean.items():
                if isinstance(value, int | float) and math.isfinite(value):
                    self.writer.add_scalar(key, value, step)

    def advance(self, postfix: dict[str, float] | None = None) -> None:
        """Move the progress bar one step, showing ``postfix`` (losses, accuracy)."""
        if self.bar is not None:
            self.bar.update(1)
            if postfix:
                self.bar.set_postfix({k: f"{v:.3g}" for k, v in postfix.items()}, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.writer is not None:
            self.writer.close()


def _plain(value: Any) -> Any:
    if isinstance(value, Tensor):
        value = value.detach().cpu()
        return value.item() if value.numel() == 1 else value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def mesh_volume(verts: Tensor, faces: Tensor) -> Tensor:
    """Signed enclosed volume of closed meshes (B, V, 3) with faces (F, 3), shape (B,)."""
    v0, v1, v2 = (verts[:, faces[:, k]] for k in range(3))  # (B, F, 3) each
    return (v0 * torch.cross(v1, v2, dim=-1)).sum(dim=(-1, -2)) / 6.0


def sweep_metrics(meshes: Tensor, faces: Tensor, closed: bool, up_axis: int = 2) -> dict:
    """How meshes change along an r sweep (DESIGN.md §5: track the dynamic range of r).

    Args:
        meshes: (Z, S, V, 3): Z latent codes, S values of r from -1 to 1 (first attribute).
        faces: (F, 3).
        closed: the meshes are closed (volume is meaningful).
        up_axis: axis of the height.

    Returns:
        Mean height (and volume, litres) at r = -1 and r = +1, and the fraction of codes for
        which each rises monotonically with r.
    """
    z_count, s_count = meshes.shape[:2]
    flat = meshes.reshape(z_count * s_count, *meshes.shape[2:])
    out: dict[str, float] = {}
    height = (flat[..., up_axis].amax(-1) - flat[..., up_axis].amin(-1)).reshape(z_count, s_count)
    values = {"height_m": height}
    if closed:
        values["volume_l"] = 1000.0 * mesh_volume(flat, faces).reshape(z_count, s_count)
    for name, v in values.items():
        out[f"sweep/{name}_rmin"] = float(v[:, 0].mean())
        out[f"sweep/{name}_rmax"] = float(v[:, -1].mean())
        out[f"sweep/{name}_monotonic"] = float((v.diff(dim=1) > 0).all(dim=1).double().mean())
    return out


def render_sweep(
    meshes: Tensor, faces: np.ndarray, r_values: Tensor, path: Path, name: str
) -> Path | None:
    """Render a (Z, S, V, 3) sweep as a Z x S grid PNG at ``path``; None if rendering fails."""
    from rank3dgan.render import render_grid, save_png

    z_count, s_count = meshes.shape[:2]
    flat = meshes.reshape(z_count * s_count, *meshes.shape[2:]).cpu().numpy()
    labels = [f"{name}={float(r):+.2f}" for _ in range(z_count) for r in r_values]
    image = render_grid(flat, faces, rows=z_count, cols=s_count, labels=labels, size=128)
    return save_png(image, path)
