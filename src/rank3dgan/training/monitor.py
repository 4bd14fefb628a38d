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
    """Appends one JSON object per record to ``RUN/log.jsonl``, mirrors scalars to TensorBoard
    (``RUN/tensorboard``) when ``torch.utils.tensorboard`` imports, and shows one progress bar
    over the whole run: the GAN steps, then the encoder steps, with the time left for both.

    Args:
        run_dir: the run directory.
        phases: steps of each phase in order, e.g. ``{"GAN": 1200, "encoder": 500}``.
        done: steps of each phase already done (after a resume).
        enabled: False on non-zero ranks (everything becomes a no-op).
        progress: show a tqdm progress bar (if tqdm is installed and stderr is a terminal
            or ``progress`` is forced True).
    """

    def __init__(
        self,
        run_dir: Path,
        phases: dict[str, int],
        done: dict[str, int] | None = None,
        enabled: bool = True,
        progress: bool | None = None,
    ) -> None:
        self.enabled = enabled
        self.path = run_dir / "log.jsonl"
        self.phases = dict(phases)
        self.done = {name: (done or {}).get(name, 0) for name in phases}
        self.seconds = dict.fromkeys(phases, 0.0)
        self.phase: str | None = None
        self.writer = None
        self.bar = None
        self.show = False
        self.start = self.phase_start = time.perf_counter()
        if not enabled:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(run_dir / "tensorboard"))
        except ImportError:  # tensorboard not installed: JSON lines only
            self.writer = None
        self.show = sys.stderr.isatty() if progress is None else progress

    def begin(self, phase: str) -> None:
        """Start counting the steps of ``phase``; the bar's label names it and what follows."""
        self._stop_clock()
        self.phase, self.phase_start = phase, time.perf_counter()
        names = list(self.phases)
        later = [f"{self.phases[n]} {n}" for n in names[names.index(phase) + 1 :]]
        label = phase + (f" (then {', '.join(later)})" if later else "")
        if self.bar is not None:
            self.bar.set_description(label, refresh=False)
            self.bar.set_postfix({})  # the last phase's losses
        elif self.enabled and self.show:
            try:
                from tqdm import tqdm
            except ImportError:
                return
            total, initial = sum(self.phases.values()), sum(self.done.values())
            self.bar = tqdm(
                total=total, initial=initial, desc=label, dynamic_ncols=True, unit="step"
            )

    def _stop_clock(self) -> None:
        if self.phase is not None:
            self.seconds[self.phase] += time.perf_counter() - self.phase_start
            self.phase_start = time.perf_counter()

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
        """Count one step of the current phase and move the bar, showing ``postfix`` (losses,
        accuracy)."""
        if self.phase is not None:
            self.done[self.phase] += 1
        if self.bar is not None:
            self.bar.update(1)
            if postfix:
                self.bar.set_postfix({k: f"{v:.3g}" for k, v in postfix.items()}, refresh=False)

    def summary(self) -> str:
        """What the run did, phase by phase: ``"4 GAN + 300 encoder steps in 9m12s (GAN 5s,
        encoder 9m07s)"`` (times of this process; a resumed run counts its own)."""
        self._stop_clock()
        steps = " + ".join(f"{self.done[n]} {n}" for n in self.phases)
        times = ", ".join(f"{n} {_duration(self.seconds[n])}" for n in self.phases)
        return f"{steps} steps in {_duration(sum(self.seconds.values()))} ({times})"

    def close(self) -> None:
        self._stop_clock()
        if self.bar is not None:
            self.bar.close()
        if self.writer is not None:
            self.writer.close()


def _duration(seconds: float) -> str:
    """``5s``, ``9m07s``, ``1h02m``."""
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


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
    """How meshes change along an r sweep (the dynamic range of r during training).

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
