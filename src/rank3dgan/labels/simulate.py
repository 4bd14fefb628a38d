"""A simulated labeller: answers a session's questions from a hidden parameter of the dataset.

It goes through the same `LabelSession.next_pair` / `answer` calls as the page's server, so
its answers land in the answers file and reach the scorer exactly as a person's would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rank3dgan.labels.session import LabelError, LabelSession


@dataclass(frozen=True)
class SimulatedLabeller:
    """Answers by a hidden per-mesh value, with noise.

    Attributes:
        values: (N,) the hidden quantity (e.g. anny's ``muscle`` of every mesh).
        flip: probability that a decisive answer is reversed.
        same_band: pairs closer than this (in standard deviations of `values`) are answered
            "about the same".
        seed: seeds the noise.
        name: the labeller id written to the answers file.
    """

    values: np.ndarray
    flip: float = 0.0
    same_band: float = 0.0
    seed: int = 0
    name: str = "simulated"

    def __post_init__(self) -> None:
        if not 0.0 <= self.flip <= 1.0:
            raise LabelError(f"flip rate must be in [0, 1], got {self.flip}")
        if self.same_band < 0:
            raise LabelError(f"same band must be >= 0, got {self.same_band}")

    def run(self, session: LabelSession, count: int) -> None:
        """Answer `count` questions of the session."""
        rng = np.random.default_rng(self.seed)
        band = self.same_band * float(np.std(self.values))
        question = session.next_pair(self.name)
        for _ in range(count):
            a, b = self.values[question["left"]], self.values[question["right"]]
            if abs(a - b) <= band:
                answer = "same"
            else:
                answer = "left" if a > b else "right"
                if rng.random() < self.flip:
                    answer = "right" if answer == "left" else "left"
            question = session.answer(self.name, question["pair"], answer)


def hidden_values(dataset, name: str) -> np.ndarray:
    """(N,) a dataset's source parameter or attribute by name, or one value per mesh read
    from a ``.npy`` file (for a folder of your own meshes whose hidden quantity you know).

    Raises:
        LabelError: the dataset has neither a parameter nor a known attribute of that name,
            or the file does not hold N finite values.
    """
    if name.endswith(".npy"):
        try:
            values = np.load(name, allow_pickle=False).astype(np.float64)
        except (OSError, ValueError) as e:
            raise LabelError(f"{name}: unreadable values file ({e})") from None
        if values.shape != (len(dataset),) or not np.isfinite(values).all():
            raise LabelError(
                f"{name}: needs {len(dataset)} finite values (one per mesh of {dataset.path}), "
                f"found shape {values.shape}"
            )
        return values
    params = list(dataset.meta.get("param_names", []))
    if name in params:
        return np.asarray(dataset.params[:, params.index(name)], np.float64)
    if name in dataset.attribute_names:
        values = np.asarray(dataset.attributes[:, dataset.attribute_names.index(name)], np.float64)
        if np.isfinite(values).all():
            return values
    raise LabelError(
        f"{dataset.path}: no parameter or known attribute {name!r} to simulate from; it has "
        f"parameters {params} and attributes {list(dataset.attribute_names)}"
    )
