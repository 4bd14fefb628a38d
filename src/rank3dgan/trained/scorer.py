"""Linear attribute scorers of real meshes, learnt from the same pairwise comparisons as the GAN,
and the real data's quantiles of their scores.

The critic's rank head is trained to separate the two ends of each pair: it orders the ends
well but the middle of the range poorly (Spearman 0.89 with the true weight on held-out
anny-body-lite meshes), and its score saturates, so neither an encoded r* nor the slider's
calibration can be read from it. A logistic ranker on the training meshes' leading whitened PCA
coefficients, fitted on the same training pairs (Bradley-Terry: P(i > j) = sigmoid(w . (c_i -
c_j))), orders the whole range (Spearman 0.99 on held-out bodies) and is linear in the
vertices, so it applies to any mesh on the template: a real one, G's, or a baseline's.

Its scores of the training meshes give the data's scale: a mesh's quantile is F(s(x)), F the
empirical distribution of the training scores, and its *position* on the user's scale is that
quantile mapped linearly from [4%, 96%] (``QUANTILE_ENDS``) onto [-1, 1]: position 0 is the
median real mesh, +-1 the 4th and 96th percentiles, so the slider's ends stay inside the real
range and ``edit --to R`` lands within 0.04 of quantile (R + 1) / 2 (exactly at
:func:`quantile_of_user` (R)). Real meshes beyond those percentiles have positions up to
+-1.087. :mod:`rank3dgan.trained.calibration` maps positions onto G's r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

QUANTILE_ENDS = (0.04, 0.96)
"""The real quantiles at the user's r = -1 and +1."""


def quantile_of_user(r: Tensor | np.ndarray | float):
    """The real quantile a position on the user's scale stands for (linear, not clipped)."""
    lo, hi = QUANTILE_ENDS
    return lo + (hi - lo) * (r + 1) / 2


def user_of_quantile(q: Tensor | np.ndarray | float):
    """The position on the user's scale of a real quantile (inverse of quantile_of_user)."""
    lo, hi = QUANTILE_ENDS
    return 2 * (q - lo) / (hi - lo) - 1


@dataclass
class AttributeScorer:
    """Per attribute a linear score ``s_a(x) = <direction_a, x - mean>`` and the sorted
    scores of the training meshes."""

    mean: Tensor
    """Mean training mesh, shape (V, 3), metres."""
    directions: Tensor
    """Score directions in vertex space, shape (A, V, 3) (1 / metre)."""
    sorted_scores: Tensor
    """Training meshes' scores, sorted, shape (A, N)."""
    names: tuple[str, ...]
    """The attributes, in r's column order."""

    def score(self, verts: Tensor) -> Tensor:
        """Scores of meshes (B, V, 3) -> (B, A)."""
        d = (verts.to(self.mean) - self.mean).reshape(len(verts), -1)
        return d @ self.directions.reshape(len(self.names), -1).T

    def quantile_of_score(self, score: Tensor) -> Tensor:
        """Empirical CDF of the training scores at ``score`` (B, A) -> (B, A) in [0, 1]
        (linear between sorted scores)."""
        out = torch.empty_like(score, dtype=torch.float64)
        n = self.sorted_scores.shape[1]
        levels = np.linspace(0.0, 1.0, n)
        for a in range(len(self.names)):
            s = self.sorted_scores[a].double().cpu().numpy()
            out[:, a] = torch.from_numpy(np.interp(score[:, a].double().cpu().numpy(), s, levels))
        return out.to(score)

    def quantile(self, verts: Tensor) -> Tensor:
        """Real-data quantile of each mesh's score, (B, V, 3) -> (B, A) in [0, 1]."""
        return self.quantile_of_score(self.score(verts))

    def position(self, verts: Tensor) -> Tensor:
        """Position on the user's scale (:func:`user_of_quantile` of the quantile): (B, V, 3)
        -> (B, A), in [-1.087, 1.087]."""
        return user_of_quantile(self.quantile(verts))

    def level(self, quantile: Tensor) -> Tensor:
        """The score of the real (training) mesh at each quantile's rank: (B, A) in [0, 1] ->
        (B, A).

        The nearest rank, not an interpolation between neighbours: where the data has a gap
        (anny-face's two-humped gender, age and fat), the two middle meshes lie on either side
        of it and their mean is a score no real mesh has, so the median of a sorted sample
        would send the slider's r = 0 (and ``edit --to 0``) into the gap. On continuous data
        the two differ by less than one mesh's rank.
        """
        out = torch.empty_like(quantile, dtype=torch.float64)
        n = self.sorted_scores.shape[1]
        for a in range(len(self.names)):
            s = self.sorted_scores[a].double().cpu().numpy()
            q = np.clip(quantile[:, a].double().cpu().numpy(), 0.0, 1.0)
            out[:, a] = torch.from_numpy(s[np.floor(q * (n - 1) + 0.5).astype(np.int64)])
        return out.to(quantile)

    def to(self, device: torch.device | str) -> AttributeScorer:
        return AttributeScorer(
            self.mean.to(device), self.directions.to(device), self.sorted_scores, self.names
        )

    def state(self) -> dict:
        """Checkpoint form."""
        return {
            "mean": self.mean.cpu(),
            "directions": self.directions.cpu(),
            "sorted_scores": self.sorted_scores.cpu(),
            "names": list(self.names),
        }

    @classmethod
    def from_state(cls, state: dict) -> AttributeScorer:
        return cls(
            state["mean"].float(),
            state["directions"].float(),
            state["sorted_scores"].float(),
            tuple(state["names"]),
        )


def fit_scorer(
    verts: Tensor,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    labels: np.ndarray,
    names: tuple[str, ...],
    size: int = 32,
    strength: float = 1.0,
) -> AttributeScorer:
    """Fit one logistic ranker per attribute on the training pairs.

    Args:
        verts: training meshes, shape (N, V, 3); the pair indices refer to its rows.
        pair_i, pair_j: (P,) mesh indices of the training pairs.
        labels: (P, A) int: 1 = i has more, 0 = less, -1 = not compared.
        names: the A attribute names.
        size: leading PCA directions the ranker reads (at most N - 1).
        strength: inverse L2 strength C of scikit-learn's ``LogisticRegression``.

    Returns:
        The scorer, with the scores of all N meshes as the real scale.

    Raises:
        ValueError: an attribute with no compared pair, or with only one label value.
    """
    from sklearn.linear_model import LogisticRegression

    from rank3dgan.models.basis import LinearBasis

    verts = verts.double()
    basis = LinearBasis.fit(verts, min(size, len(verts) - 1))
    coeffs = basis.coefficients(verts.float()).double().numpy()  # (N, K) whitened
    directions = []
    for a, name in enumerate(names):
        keep = labels[:, a] >= 0
        if not keep.any() or len(np.unique(labels[keep, a])) < 2:
            raise ValueError(f"attribute {name!r}: the training pairs do not compare it both ways")
        d = coeffs[pair_i[keep]] - coeffs[pair_j[keep]]  # (P', K)
        y = labels[keep, a].astype(np.int64)
        x = np.concatenate((d, -d))  # each pair both ways: the ranker has no bias to learn
        fit = LogisticRegression(C=strength, fit_intercept=False, max_iter=2000)
        fit.fit(x, np.concatenate((y, 1 - y)))
        w = torch.from_numpy(fit.coef_[0])  # (K,) on whitened coefficients
        directions.append(
            torch.einsum("k,kvc->vc", w / basis.std.double(), basis.components.double())
        )
    direction = torch.stack(directions).float()  # (A, V, 3)
    mean = verts.mean(0).float()
    scores = (verts.float() - mean).reshape(len(verts), -1) @ direction.reshape(len(names), -1).T
    return AttributeScorer(mean, direction, scores.T.sort(dim=1).values, tuple(names))
