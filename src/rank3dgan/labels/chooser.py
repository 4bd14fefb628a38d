"""Which pair to ask next: ``active`` (the pair the scorer knows least about) or ``random``.

Pairs are drawn within one side of the dataset's train/held-out mesh split, never across it,
so every answer can be used: a share of the questions equal to the dataset's held-out
fraction compares two held-out meshes (random pairs, so the held-out answers judge the slider
without bias), the rest compare two training meshes. No unordered pair is asked twice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rank3dgan.labels.scorer import RankerFit

STRATEGIES = ("active", "random")


@dataclass
class PairChooser:
    """Draws the next question.

    Attributes are set at construction; `asked` grows as pairs are handed out.
    """

    features: np.ndarray
    """(N, K) the scorer's features."""
    train: np.ndarray
    """(M,) indices of the training meshes."""
    holdout: np.ndarray
    """(H,) indices of the held-out meshes."""
    strategy: str = "active"
    holdout_share: float = 0.1
    """Fraction of questions among the held-out meshes."""
    explore: float = 0.15
    """Fraction of active questions drawn at random, so the choice does not fix on a region."""
    warmup: int = 10
    """Training answers before active choice starts (random until then)."""
    candidates: int = 2000
    """Random candidate pairs scored per active question."""
    seed: int = 0
    asked: set[tuple[int, int]] = field(default_factory=set)
    """Unordered pairs handed out so far (min, max)."""

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(
                f"unknown strategy {self.strategy!r}; choose {' or '.join(STRATEGIES)}"
            )
        if len(self.train) < 2:
            raise ValueError(f"need at least 2 training meshes to ask about, got {len(self.train)}")
        self.rng = np.random.default_rng(self.seed)
        self._questions = 0

    def _random_pairs(self, pool: np.ndarray, count: int) -> np.ndarray:
        """(C, 2) random distinct-mesh pairs from a pool, not yet asked."""
        ij = self.rng.integers(len(pool), size=(count, 2))
        ij = pool[ij]
        keep = ij[:, 0] != ij[:, 1]
        lo, hi = np.minimum(ij[:, 0], ij[:, 1]), np.maximum(ij[:, 0], ij[:, 1])
        if self.asked:
            keep &= np.array([(a, b) not in self.asked for a, b in zip(lo, hi, strict=True)])
        return ij[keep]

    def peek(self, fit: RankerFit | None, trained_answers: int) -> tuple[int, int]:
        """The pair `choose` would return now, leaving the chooser as it is."""
        state, questions = self.rng.bit_generator.state, self._questions
        try:
            left, right, _ = self.choose(fit, trained_answers, record=False)
        finally:
            self.rng.bit_generator.state, self._questions = state, questions
        return left, right

    def choose(
        self, fit: RankerFit | None, trained_answers: int, record: bool = True
    ) -> tuple[int, int, int]:
        """The next question.

        Args:
            fit: the current scorer (None before any answer).
            trained_answers: training answers so far.
            record: add the pair to `asked` (False for a look ahead, `peek`).

        Returns:
            (left, right, split): two mesh indices, left shown on the left, and 0 for a
            training pair, 1 for a held-out one.
        """
        self._questions += 1
        # Held-out questions at a steady rate: question q is held out when floor(q * share)
        # steps up, so the share holds from the first questions on.
        share = self.holdout_share if len(self.holdout) >= 2 else 0.0
        held = int(self._questions * share) > int((self._questions - 1) * share)
        pool = self.holdout if held else self.train
        active = (
            self.strategy == "active"
            and not held
            and fit is not None
            and trained_answers >= self.warmup
            and self.rng.random() >= self.explore
        )
        for count in (self.candidates if active else 16, 20000):
            pairs = self._random_pairs(pool, count)
            if len(pairs):
                break
        else:
            raise ValueError(
                f"every pair of the {len(pool)} {'held-out' if held else 'training'} meshes "
                "has been asked"
            )
        if active:
            diff = self.features[pairs[:, 0]] - self.features[pairs[:, 1]]
            pick = pairs[int(np.argmax(fit.information(diff)))]
        else:
            pick = pairs[0]
        left, right = int(pick[0]), int(pick[1])
        if record:
            self.asked.add((min(left, right), max(left, right)))
        return left, right, int(held)
