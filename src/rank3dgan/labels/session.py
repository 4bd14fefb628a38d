"""A labelling session: the answers file, the scorer refitted on every answer, and each
labeller's pending question. The page's server and the simulated labeller both go through
`LabelSession.next_pair` / `answer` / `undo`; the session is thread-safe.
"""

from __future__ import annotations

import os
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rank3dgan.data import load_dataset
from rank3dgan.data.pairs import HOLDOUT, TRAIN
from rank3dgan.labels.answers import ANSWERS, UNDO, AnswersFile, read_answers
from rank3dgan.labels.chooser import PairChooser
from rank3dgan.labels.scorer import RankerFit, answer_targets, fit_ranker, pca_features

CERTAINTY_MESHES = 400
"""Meshes the progress line's certainty is computed on (a fixed random subset)."""


class LabelError(ValueError):
    """A request the session cannot take; the message is for the person labelling."""


@dataclass
class _Given:
    """One live answer, as the session keeps it."""

    seq: int
    labeller: str
    left: int
    right: int
    answer: str
    split: int


class LabelSession:
    """Collects comparisons of one attribute over a dataset directory's meshes.

    Args:
        data: the dataset directory.
        attribute: the attribute's name (a word: letters, digits, ``_`` or ``-``).
        out: the answers CSV; an existing one is resumed.
        question: the question shown (default "Which is more NAME?").
        strategy: ``active`` or ``random`` (`PairChooser`).
        seed: seeds the pair choice.
        features: K PCA coefficients the scorer uses.
        prior: the scorer's prior precision.
    """

    def __init__(
        self,
        data: str | os.PathLike,
        attribute: str,
        out: str | os.PathLike,
        question: str | None = None,
        strategy: str = "active",
        seed: int = 0,
        features: int = 16,
        prior: float = 10.0,
    ) -> None:
        if not attribute or not all(c.isalnum() or c in "_-" for c in attribute):
            raise LabelError(
                f"attribute name {attribute!r} must be a word (letters, digits, _ or -)"
            )
        self.dataset = load_dataset(data)
        self.attribute = attribute
        self.question = question or f"Which is more {attribute.replace('_', ' ')}?"
        self.prior = prior
        self.lock = threading.RLock()
        n = len(self.dataset)
        self.features = pca_features(np.asarray(self.dataset.verts), features, seed)
        split = self.dataset.mesh_split
        self.chooser = PairChooser(
            self.features,
            np.flatnonzero(split == TRAIN),
            np.flatnonzero(split == HOLDOUT),
            strategy=strategy,
            holdout_share=float(self.dataset.meta.get("holdout", 0.1)),
            seed=seed,
        )
        rng = np.random.default_rng(seed)
        self._probe = np.sort(rng.permutation(n)[:CERTAINTY_MESHES])
        self.given: list[_Given] = []
        self.pending: dict[str, tuple[str, int, int, int]] = {}
        """labeller -> (pair id, left, right, split)."""
        self.fit: RankerFit | None = None
        self._certainty = 0.0
        self._resume(Path(out))
        self.file = AnswersFile(out)
        self._refit()

    # ------------------------------------------------------------------------------------------
    def _resume(self, path: Path) -> None:
        if not path.exists() or path.stat().st_size == 0:
            return
        AnswersFile(path).close()  # checks the header, cuts a torn last row
        old = read_answers(path, len(self.dataset))
        other = {a for a in old.attribute if a and a != self.attribute}
        if other:
            raise LabelError(
                f"{path} holds answers about {sorted(other)}, not {self.attribute!r}; choose "
                "another --out"
            )
        split = self.dataset.mesh_split
        for k in range(len(old)):
            i, j = int(old.left[k]), int(old.right[k])
            self.given.append(
                _Given(int(old.seq[k]), old.labeller[k], i, j, old.answer[k], int(split[i]))
            )
            self.chooser.asked.add((min(i, j), max(i, j)))

    def _fit(self, given: list[_Given]) -> RankerFit:
        train = [g for g in given if g.split == TRAIN]
        target, usable = answer_targets([g.answer for g in train])
        left = np.array([g.left for g in train], np.int64)[usable]
        right = np.array([g.right for g in train], np.int64)[usable]
        diff = self.features[left] - self.features[right]
        return fit_ranker(diff, target[usable], np.ones(len(diff)), self.prior)

    def _refit(self) -> None:
        self.fit = self._fit(self.given)
        trained = any(g.split == TRAIN and g.answer != "unsure" for g in self.given)
        self._certainty = self.fit.certainty(self.features[self._probe]) if trained else 0.0

    def _trained_answers(self, given: list[_Given] | None = None) -> int:
        return sum(g.split == TRAIN and g.answer != "unsure" for g in given or self.given)

    def _question(self, labeller: str) -> dict:
        if labeller not in self.pending:
            left, right, split = self.chooser.choose(self.fit, self._trained_answers())
            self.pending[labeller] = (uuid.uuid4().hex[:12], left, right, split)
        pair, left, right, _ = self.pending[labeller]
        return {"pair": pair, "left": left, "right": right, "progress": self.progress()}

    @staticmethod
    def _check_labeller(labeller: str) -> str:
        labeller = str(labeller or "").strip()
        if (
            not labeller
            or len(labeller) > 64
            or not all(c.isalnum() or c in "_-" for c in labeller)
        ):
            raise LabelError(f"labeller id {labeller!r} must be 1-64 letters, digits, _ or -")
        return labeller

    # ------------------------------------------------------------------------------------------
    def new_labeller(self) -> str:
        """A fresh labeller id."""
        return uuid.uuid4().hex[:10]

    def next_pair(self, labeller: str) -> dict:
        """The labeller's pending question, drawing one if there is none.

        Returns:
            ``{"pair": id, "left": index, "right": index, "progress": progress()}``.
        """
        labeller = self._check_labeller(labeller)
        with self.lock:
            return self._question(labeller)

    def answer(self, labeller: str, pair: str, answer: str) -> dict:
        """Record an answer to the labeller's pending question and draw the next.

        The row is synced to disk before this returns.

        Raises:
            LabelError: an unknown answer, or a pair that is not this labeller's pending one.
        """
        labeller = self._check_labeller(labeller)
        if answer not in ANSWERS:
            raise LabelError(f"answer {answer!r} is not one of {', '.join(ANSWERS)}")
        with self.lock:
            pending = self.pending.get(labeller)
            if pending is None or pending[0] != pair:
                raise LabelError(
                    f"pair {pair!r} is not the question shown to {labeller} (it was answered "
                    "already, or the page is stale); reload the page"
                )
            _, left, right, split = pending
            seq = self.file.append(labeller, self.attribute, left, right, answer)
            self.given.append(_Given(seq, labeller, left, right, answer, split))
            del self.pending[labeller]
            if split == TRAIN and answer != "unsure":
                self._refit()
            return self._question(labeller)

    def undo(self, labeller: str) -> dict:
        """Take back the labeller's last answer; its pair becomes the pending question again.

        Raises:
            LabelError: the labeller has no answer to take back.
        """
        labeller = self._check_labeller(labeller)
        with self.lock:
            last = next((g for g in reversed(self.given) if g.labeller == labeller), None)
            if last is None:
                raise LabelError("nothing to undo: no answer of this session is left")
            self.file.append(labeller, self.attribute, last.left, last.right, UNDO, last.seq)
            self.given.remove(last)
            old = self.pending.pop(labeller, None)
            if old is not None:  # the skipped question may be asked again later
                self.chooser.asked.discard((min(old[1], old[2]), max(old[1], old[2])))
            self.pending[labeller] = (uuid.uuid4().hex[:12], last.left, last.right, last.split)
            if last.split == TRAIN:
                self._refit()
            return self._question(labeller)

    def upcoming(self, labeller: str) -> list[int]:
        """The meshes the labeller may be shown next, one pair per likely answer to the pending
        question (left or right; one pair for random choice, which does not depend on it), so
        that their pictures can be drawn while the person looks at the current pair.

        The pairs are drawn exactly as `answer` would draw them, from a copy of the chooser's
        random state: with no other labeller answering in between, one of them is the pair
        that `answer` then returns. Nothing is recorded.
        """
        labeller = self._check_labeller(labeller)
        with self.lock:
            pending = self.pending.get(labeller)
            if pending is None:
                return []
            _, left, right, split = pending
            outcomes = ("left", "right") if self.chooser.strategy == "active" else ("left",)
            meshes: list[int] = []
            for outcome in outcomes:
                given = [*self.given, _Given(-1, labeller, left, right, outcome, split)]
                fit = self._fit(given) if split == TRAIN else self.fit
                pair = self.chooser.peek(fit, self._trained_answers(given))
                meshes += [m for m in pair if m not in meshes]
            return meshes

    def progress(self) -> dict:
        """Counts and how sure the current ranking is (``text`` is one line for the page)."""
        with self.lock:
            n = len(self.given)
            held = [g for g in self.given if g.split == HOLDOUT and g.answer in ("left", "right")]
            agree = 0
            if held and self.fit is not None:
                s = self.fit.scores(self.features)
                agree = sum((s[g.left] > s[g.right]) == (g.answer == "left") for g in held)
            text = (
                f"{n} answers ({n - sum(g.split == HOLDOUT for g in self.given)} train, "
                f"{sum(g.split == HOLDOUT for g in self.given)} held out)"
                f" · ranking {self._certainty:.2f} sure"
            )
            if held:
                text += f" · agrees with {agree} of {len(held)} held-out answers"
            return {
                "answers": n,
                "labellers": len({g.labeller for g in self.given}),
                "certainty": round(self._certainty, 4),
                "holdout_agreement": agree / len(held) if held else None,
                "text": text,
            }

    def scores(self) -> np.ndarray:
        """(N,) the current scorer's score of every mesh."""
        with self.lock:
            return self.fit.scores(self.features)

    def close(self) -> None:
        self.file.close()
