"""The real data's scale that a scorer carries: quantiles of scores and scores at quantiles."""

from __future__ import annotations

import numpy as np
import torch

from rank3dgan.trained.scorer import AttributeScorer


def _scorer(sorted_scores: np.ndarray) -> AttributeScorer:
    """A one-vertex, one-attribute scorer whose score is the vertex's x coordinate."""
    directions = torch.tensor([[[1.0, 0.0, 0.0]]])
    return AttributeScorer(
        torch.zeros(1, 3), directions, torch.from_numpy(sorted_scores).float()[None], ("a",)
    )


def _slow_level(sorted_scores: np.ndarray, q: float) -> float:
    """The score of the training mesh whose rank is nearest q * (N - 1), ties upwards."""
    ranks = np.arange(len(sorted_scores))
    distance = np.abs(ranks - q * (len(sorted_scores) - 1))
    best = np.flatnonzero(distance <= distance.min() + 1e-9)
    return float(sorted_scores[best.max()])


def test_level_is_a_real_meshs_score_even_across_a_gap():
    # Two humps, like anny-face's gender: uniform over [0, 0.3] and [0.7, 1], 50 meshes each.
    scores = np.sort(np.concatenate([np.linspace(0, 0.3, 50), np.linspace(0.7, 1.0, 50)]))
    scorer = _scorer(scores)
    q = torch.linspace(0, 1, 201, dtype=torch.float64)[:, None]
    got = scorer.level(q)[:, 0].numpy()
    expected = np.array([_slow_level(scores, float(x)) for x in q[:, 0]])
    np.testing.assert_allclose(got, expected, atol=1e-6)
    # The median lands on a real mesh (the upper hump's first), not in the gap at 0.5.
    median = float(scorer.level(torch.tensor([[0.5]]))[0, 0])
    assert median == np.float32(0.7)
    # Outside [0, 1] the level stops at the real ends.
    ends = scorer.level(torch.tensor([[-0.2], [1.3]]))[:, 0]
    torch.testing.assert_close(ends, torch.tensor([0.0, 1.0]))


def test_level_and_quantile_are_inverse_on_the_real_scores():
    scores = np.sort(np.random.default_rng(0).normal(size=300))
    scorer = _scorer(scores)
    q = torch.linspace(0, 1, 300, dtype=torch.float64)[:, None]  # each mesh's own rank
    levels = scorer.level(q)
    torch.testing.assert_close(levels[:, 0], torch.from_numpy(scores).float().double())
    torch.testing.assert_close(scorer.quantile_of_score(levels), q, atol=1e-6, rtol=0)
