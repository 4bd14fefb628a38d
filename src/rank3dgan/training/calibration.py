"""Post-hoc slider calibration: r = -1 ... +1 spans the data's range, no further.

The generator's rank loss rewards an ever larger score gap, so G(z, +-1) can overshoot the
real meshes' range of the attribute. After training, the real-data scorer's score of G(z, r) is
traced over G's r; each knot of the user's slider [-1, 1] goes to where the median score over z
reaches the real data's score at the matching quantile (:func:`fit_quantile_calibration`). The
map only ever uses G's trained range [-1, 1] (G never sees r outside it in training, so it is
not extrapolated). The map itself, :class:`SliderCalibration`, is part of the trained model
(:mod:`rank3dgan.trained.calibration`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor

from rank3dgan.trained.calibration import SliderCalibration, crossing
from rank3dgan.trained.scorer import AttributeScorer, quantile_of_user

__all__ = ["SliderCalibration", "crossing", "fit_quantile_calibration"]


@torch.no_grad()
def fit_quantile_calibration(
    meshes: Callable[[Tensor, Tensor], Tensor],
    scorer: AttributeScorer,
    latent_dim: int,
    device: torch.device | str = "cpu",
    count: int = 64,
    points: int = 41,
    knots: int = 21,
    seed: int = 0,
) -> tuple[SliderCalibration, dict]:
    """Fit the slider so that the user's r = R puts the median sample at the real data's
    quantile ``quantile_of_user(R)`` of each attribute (4% at R = -1, 96% at +1; within 0.04
    of (R + 1) / 2 everywhere: :mod:`rank3dgan.trained.scorer`).

    The scorer (:mod:`rank3dgan.trained.scorer`) measures G(z, t) over a grid of G's r; the
    median over ``count`` codes, made non-decreasing by a running max, is the score curve. Each
    user knot u goes to the first t where the curve reaches the real score at that quantile.
    Uniform user r then gives the real data's own spread of the attribute (between its 4th and
    96th percentiles), and r = +-1 lands inside the real range instead of beyond it.

    Args:
        meshes: (z (B, latent_dim), G's r (B, A)) -> meshes (B, V, 3), uncalibrated.
        scorer: the real-data scorer of the model's attributes.
        latent_dim: z's dimension.
        count: codes per grid point.
        points: grid points of G's r over [-1, 1].
        knots: knots of the user's r over [-1, 1].
        seed: seeds z.

    Returns:
        The calibration (``scale="quantile"``) and a JSON-able record: the grid, the median
        score curves, the knots, and per attribute the fraction of knots whose target the curve
        reached (``reached`` < 1: G cannot make the real data's extremes at the median).
    """
    num_attr = len(scorer.names)
    z = torch.randn(count, latent_dim, generator=torch.Generator().manual_seed(seed)).to(device)
    t = np.linspace(-1.0, 1.0, points)
    u = np.linspace(-1.0, 1.0, knots)
    q = quantile_of_user(u)
    model_knots, record = [], {"r": t.tolist(), "user": u.tolist(), "attributes": []}
    for a in range(num_attr):
        curve = []
        for value in t:
            r = torch.zeros(count, num_attr, device=device)
            r[:, a] = float(value)
            curve.append(float(scorer.score(meshes(z, r))[:, a].median()))
        levels = scorer.level(torch.from_numpy(np.repeat(q[:, None], num_attr, 1)))[:, a].numpy()
        run = np.maximum.accumulate(np.asarray(curve))
        row = spread_unreached(
            np.array([crossing(t, curve, float(x), "low") for x in levels]),
            (levels >= run[0]) & (levels <= run[-1]),
        )
        model_knots.append(row)
        record["attributes"].append(
            {
                "score": curve,
                "targets": levels.tolist(),
                "model": row.tolist(),
                "reached": float(np.mean((levels >= run[0]) & (levels <= run[-1]))),
            }
        )
    model = torch.tensor(np.stack(model_knots), dtype=torch.float32)
    cal = SliderCalibration(model[:, 0], model[:, -1], torch.tensor(u, dtype=torch.float32),
                            model, "quantile")  # fmt: skip
    return cal, record


def spread_unreached(row: np.ndarray, reached: np.ndarray) -> np.ndarray:
    """Knots of G's r with the unreached ones spread evenly to G's ends, strictly increasing.

    Where G's median score never reaches a knot's target, :func:`crossing` clamps the knot to
    -1 or +1, which would map a whole stretch of the slider onto one G(z, r). Those knots are
    spread evenly between the last reached knot and the end instead (all of them, linearly
    over [-1, 1], when none is reached), so every move of the slider moves G's r.

    Args:
        row: (U,) non-decreasing knots in [-1, 1].
        reached: (U,) bool, whether each knot's target lies within G's score curve.

    Returns:
        (U,) strictly increasing knots in [-1, 1] (the last may pass 1 by U * 1e-6).
    """
    row = np.maximum.accumulate(np.asarray(row, dtype=np.float64))
    n = len(row)
    hit = np.flatnonzero(reached)
    if len(hit) == 0:
        return np.linspace(-1.0, 1.0, n)
    first, last = hit[0], hit[-1]
    if first > 0:  # knots below G's lowest median score: from -1 up to the first reached one
        row[: first + 1] = np.linspace(-1.0, row[first], first + 1)
    if last < n - 1:
        row[last:] = np.linspace(row[last], 1.0, n - last)
    row = np.maximum.accumulate(row)
    for k in range(1, n):  # ties (a jump of the curve) broken by a hair, to stay invertible
        row[k] = max(row[k], row[k - 1] + 1e-6)
    return row
