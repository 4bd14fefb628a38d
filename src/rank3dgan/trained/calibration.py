"""The slider calibration a trained model applies: the user's r in [-1, 1] -> the r G was
trained on, per attribute a monotone piecewise-linear map through knots (fitted after training,
on the real data's quantile scale, by
:func:`rank3dgan.training.calibration.fit_quantile_calibration`).

Older, linear calibrations onto the critic's score range (the retired "score" scale) are the
two-knot case (``low`` at r = -1, ``high`` at r = +1) and load as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


def interp(x: Tensor, xp: Tensor, fp: Tensor) -> Tensor:
    """Piecewise-linear interpolation, clamped at the ends, like ``numpy.interp``.

    Args:
        x: any shape.
        xp: (U,) increasing knots.
        fp: (U,) values at the knots.
    """
    xp, fp = xp.to(x), fp.to(x)
    k = torch.searchsorted(xp, x.contiguous()).clamp(1, len(xp) - 1)
    x0, x1, f0, f1 = xp[k - 1], xp[k], fp[k - 1], fp[k]
    w = ((x - x0) / (x1 - x0).clamp_min(1e-12)).clamp(0, 1)
    return f0 + w * (f1 - f0)


def crossing(t: np.ndarray, score: np.ndarray, level: float, side: str) -> float:
    """Where a score curve, made non-decreasing by a running max, reaches ``level``.

    Args:
        t: increasing grid, shape (T,).
        score: score at each grid point, shape (T,).
        level: the score to reach.
        side: "low" gives the first t with score >= level (t[0] when already above);
            "high" gives the last t with score <= level (t[-1] when never above).

    Returns:
        t at the crossing, linearly interpolated between grid points.
    """
    s = np.maximum.accumulate(np.asarray(score, dtype=np.float64))
    if side == "low":
        if s[0] >= level:
            return float(t[0])
        if s[-1] < level:
            return float(t[-1])
    else:
        if s[-1] <= level:
            return float(t[-1])
        if s[0] > level:
            return float(t[0])
    k = int(np.searchsorted(s, level, side="left" if side == "low" else "right"))
    k = min(max(k, 1), len(t) - 1)
    s0, s1 = s[k - 1], s[k]
    w = 0.0 if s1 <= s0 else (level - s0) / (s1 - s0)
    return float(t[k - 1] + np.clip(w, 0.0, 1.0) * (t[k] - t[k - 1]))


def _extended(x: Tensor, xp: Tensor, fp: Tensor) -> Tensor:
    """:func:`interp`, continued linearly with the end segments' slopes beyond the knots."""
    xp, fp = xp.to(x), fp.to(x)
    lo = (fp[1] - fp[0]) / (xp[1] - xp[0]).clamp_min(1e-12)
    hi = (fp[-1] - fp[-2]) / (xp[-1] - xp[-2]).clamp_min(1e-12)
    below, above = fp[0] + (x - xp[0]) * lo, fp[-1] + (x - xp[-1]) * hi
    return torch.where(x < xp[0], below, torch.where(x > xp[-1], above, interp(x, xp, fp)))


@dataclass
class SliderCalibration:
    """Per attribute, G's r at each knot of the user's r."""

    low: Tensor
    """Shape (A,): G's r at the user's r = -1."""
    high: Tensor
    """Shape (A,): G's r at the user's r = +1."""
    user: Tensor | None = None
    """Knots of the user's r, shape (U,) increasing from -1 to 1 (None: just -1 and 1)."""
    model: Tensor | None = None
    """G's r at the knots, shape (A, U), strictly increasing per row (None: low, high)."""
    scale: str = "score"
    """What the user's r means: "quantile" (r = R puts the attribute at the real data's quantile
    (R + 1) / 2, as the model's scorer measures it; what training fits) or, in older
    checkpoints, "score" (a linear map onto where G's rank score spans the real 2nd-98th
    percentiles)."""

    def __post_init__(self) -> None:
        if self.user is None or self.model is None:
            self.user = torch.tensor([-1.0, 1.0])
            self.model = torch.stack((self.low, self.high), dim=1).float()

    def to_model(self, r: Tensor) -> Tensor:
        """User r (B, A) -> the r G was trained on (B, A): through the knots, linear beyond the
        end knots (a transfer may ask for more than the slider's ends), never outside G's
        trained range [-1, 1]."""
        cols = [
            _extended(r[:, a], self.user, self.model[a]).clamp(-1, 1) for a in range(r.shape[1])
        ]
        return torch.stack(cols, dim=1)

    def to_user(self, r: Tensor) -> Tensor:
        """Model r (B, A) (e.g. the encoder's) -> user r (B, A); linear beyond the end knots,
        so values outside the calibrated range stay outside [-1, 1]."""
        cols = [_extended(r[:, a], self.model[a], self.user) for a in range(r.shape[1])]
        return torch.stack(cols, dim=1)

    def state(self) -> dict:
        return {
            "low": self.low.cpu(),
            "high": self.high.cpu(),
            "user": self.user.cpu(),
            "model": self.model.cpu(),
            "scale": self.scale,
        }

    @classmethod
    def from_state(cls, state: dict) -> SliderCalibration:
        user, model = state.get("user"), state.get("model")
        return cls(
            state["low"].float(),
            state["high"].float(),
            None if user is None else user.float(),
            None if model is None else model.float(),
            state.get("scale", "score"),
        )
