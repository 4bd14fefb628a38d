"""The slider calibration a trained model applies: the user's r in [-1, 1] -> the r G was
trained on, per attribute a linear map onto [low, high] (fitted after training by
:func:`rank3dgan.training.calibration.fit_calibration`).
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor


@dataclass
class SliderCalibration:
    """Per attribute, the model's r at the user's r = -1 (``low``) and r = +1 (``high``)."""

    low: Tensor
    """Shape (A,), in [-1, 1]."""
    high: Tensor
    """Shape (A,), in [-1, 1], > low."""

    def to_model(self, r: Tensor) -> Tensor:
        """User r (B, A) -> the r G was trained on (B, A)."""
        low, high = self.low.to(r), self.high.to(r)
        return low + (r + 1) * 0.5 * (high - low)

    def to_user(self, r: Tensor) -> Tensor:
        """Model r (B, A) (e.g. the encoder's) -> user r (B, A)."""
        low, high = self.low.to(r), self.high.to(r)
        return 2 * (r - low) / (high - low) - 1

    def state(self) -> dict:
        return {"low": self.low.cpu(), "high": self.high.cpu()}

    @classmethod
    def from_state(cls, state: dict) -> SliderCalibration:
        return cls(state["low"].float(), state["high"].float())
