"""Multi-chart structure: landmarks, triplets (or a disk quadruplet), landmark pixels, rigidity.

A structure is a list of landmark vertex ids P and K charts, each a tuple of indices into P:
``(a, b, c)`` for a sphere chart (c, the middle, is the pi-cone) or ``(a, b, c, d)`` boundary
landmarks in boundary order for a disk chart. Cones land on fixed pixels (docs/charts.md):

* sphere: a at (n/2, n/2), b at (0, 0), c at (n/2, 0) and (0, n/2);
* disk: corners (-1, 1), (1, 1), (1, -1), (-1, -1) at (0, n/2), (0, 0), (n/2, 0), (n/2, n/2).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rank3dgan.charts.symmetry import DISK, SPHERE


class StructureError(ValueError):
    """A landmark/triplet structure is malformed or not usable; the message names the fix."""


@dataclass(frozen=True)
class ChartStructure:
    """Landmarks and the charts built on them.

    Attributes:
        landmarks: vertex ids, length P.
        charts: K tuples of indices into ``landmarks`` (3 for sphere charts, 4 for disk).
        names: optional landmark names, length P (for messages and files).
    """

    landmarks: tuple[int, ...]
    charts: tuple[tuple[int, ...], ...]
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "landmarks", tuple(int(v) for v in self.landmarks))
        object.__setattr__(self, "charts", tuple(tuple(int(i) for i in c) for c in self.charts))
        if not self.charts:
            raise StructureError("a structure needs at least one chart (triplet)")
        sizes = {len(c) for c in self.charts}
        if sizes not in ({3}, {4}):
            raise StructureError(
                "charts must all be triplets a,b,c (sphere) or all quadruplets a,b,c,d (disk);"
                f" got sizes {sorted(sizes)}"
            )
        if sizes == {4} and len(self.charts) != 1:
            raise StructureError("a disk mesh has one chart: give a single quadruplet a,b,c,d")
        p = len(self.landmarks)
        for c in self.charts:
            if min(c) < 0 or max(c) >= p:
                raise StructureError(
                    f"chart {','.join(map(str, c))} refers to landmark index {max(c)}; indices"
                    f" are 0-based positions in the landmark list (0..{p - 1})"
                )
            if len(set(c)) != len(c):
                raise StructureError(f"chart {','.join(map(str, c))} repeats a landmark")
        if self.names is not None and len(self.names) != p:
            raise StructureError(f"{len(self.names)} landmark names for {p} landmarks")

    @property
    def kind(self) -> str:
        """``"sphere"`` or ``"disk"``."""
        return DISK if len(self.charts[0]) == 4 else SPHERE

    @property
    def n_charts(self) -> int:
        return len(self.charts)

    def cones(self, k: int) -> tuple[int, ...]:
        """Vertex ids of chart k's cones, in chart order."""
        return tuple(self.landmarks[i] for i in self.charts[k])

    def landmark_pixels(self, n: int) -> np.ndarray:
        """Every (landmark, chart, row, col) where a landmark sits on a chart pixel.

        Args:
            n: grid size (even).

        Returns:
            Integer array of shape (M, 4).
        """
        h = n // 2
        if self.kind == SPHERE:
            slots = [[(h, h)], [(0, 0)], [(h, 0), (0, h)]]
        else:
            slots = [[(0, h)], [(0, 0)], [(h, 0)], [(h, h)]]
        rows = []
        for k, chart in enumerate(self.charts):
            for position, landmark in enumerate(chart):
                for r, c in slots[position]:
                    rows.append((landmark, k, r, c))
        return np.asarray(rows, dtype=np.int64)

    def landmark_pairs(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Pairs of occurrences of one landmark in two different charts.

        Returns:
            ``(first, second)``: each shape (Q, 3) of (chart, row, col).
        """
        pixels = self.landmark_pixels(n)
        first, second = [], []
        for landmark in np.unique(pixels[:, 0]):
            occ = pixels[pixels[:, 0] == landmark][:, 1:]
            # One occurrence per chart is enough (c's two pixels hold the same value).
            _, keep = np.unique(occ[:, 0], return_index=True)
            occ = occ[np.sort(keep)]
            for p, q in itertools.combinations(range(len(occ)), 2):
                first.append(occ[p])
                second.append(occ[q])
        shape = (len(first), 3)
        return (
            np.asarray(first, dtype=np.int64).reshape(shape),
            np.asarray(second, dtype=np.int64).reshape(shape),
        )

    def rigidity_matrix(self, verts: np.ndarray) -> np.ndarray:
        """Landmark-coincidence equations ``s_k p + t_k = s_m p + t_m`` at the mesh's landmarks.

        Unknowns per chart: scale s_k and translation t_k (4K columns: all scales, then the
        translations chart by chart). Chart values are affine images of the landmark positions,
        so the rank is the same for raw and normalised charts.

        Args:
            verts: shape (V, 3).

        Returns:
            Dense matrix of shape (3Q, 4K).
        """
        n = 2  # any even grid size: only which chart each occurrence is in matters
        first, second = self.landmark_pairs(n)
        pixels = self.landmark_pixels(n)
        lookup = {(k, r, c): lm for lm, k, r, c in pixels.tolist()}
        k_total = self.n_charts
        rows = np.zeros((3 * len(first), 4 * k_total))
        for q, (p1, p2) in enumerate(zip(first.tolist(), second.tolist(), strict=True)):
            x = verts[self.landmarks[lookup[tuple(p1)]]]
            for d in range(3):
                row = rows[3 * q + d]
                row[p1[0]] += x[d]
                row[p2[0]] -= x[d]
                row[k_total + 3 * p1[0] + d] += 1.0
                row[k_total + 3 * p2[0] + d] -= 1.0
        return rows

    def rigidity_rank(self, verts: np.ndarray) -> tuple[int, int]:
        """Rank of the coincidence equations and the rank a rigid structure has (4K - 4).

        The 4 missing dimensions are the global scale and translation, which no landmark
        equation can fix. A disk structure has one chart and is trivially rigid.
        """
        full = 4 * self.n_charts - 4
        if full == 0:
            return 0, 0
        matrix = self.rigidity_matrix(verts)
        if matrix.size == 0:
            return 0, full
        scale = np.abs(verts).max() or 1.0
        matrix = matrix.copy()
        matrix[:, : self.n_charts] /= scale  # balance scale and translation columns
        s = np.linalg.svd(matrix, compute_uv=False)
        rank = int((s > s[0] * 1e-9).sum()) if len(s) else 0
        return rank, full

    @property
    def landmark_names(self) -> tuple[str, ...]:
        """Landmark names (``l0``, ``l1``, ... when none were given), length P."""
        return (
            self.names
            if self.names is not None
            else tuple(f"l{k}" for k in range(len(self.landmarks)))
        )

    @property
    def groups(self) -> tuple[tuple[int, ...], ...]:
        """The charts' landmark indices (triplets or the quadruplet)."""
        return self.charts

    @property
    def triplets(self) -> tuple[tuple[int, ...], ...]:
        """The sphere charts' triplets (empty for a disk structure)."""
        return self.charts if self.kind == SPHERE else ()

    @property
    def quadruplets(self) -> tuple[tuple[int, ...], ...]:
        """The disk chart's quadruplet (empty for a sphere structure)."""
        return self.charts if self.kind == DISK else ()

    def group_vertex_ids(self) -> np.ndarray:
        """Vertex ids of every chart's cones, shape (K, 3) or (K, 4)."""
        return np.asarray(self.landmarks, dtype=np.int64)[np.asarray(self.charts, dtype=np.int64)]

    def to_json(self) -> dict:
        """JSON-friendly form (stored in ``dataset.json`` and checkpoints)."""
        return {
            "kind": self.kind,
            "landmark_names": list(self.landmark_names),
            "landmarks": list(self.landmarks),
            "triplets": [list(t) for t in self.triplets],
            "quadruplets": [list(q) for q in self.quadruplets],
        }

    @classmethod
    def from_json(cls, data: dict) -> ChartStructure:
        """Inverse of :meth:`to_json`."""
        try:
            charts = data.get("triplets") or data.get("quadruplets") or data["charts"]
            names = data.get("landmark_names")
            return cls(
                tuple(data["landmarks"]),
                tuple(tuple(c) for c in charts),
                tuple(names) if names is not None else None,
            )
        except (KeyError, TypeError) as exc:
            raise StructureError(f"malformed structure record ({exc!r})") from None

    @classmethod
    def from_names(
        cls, landmarks: dict[str, int], groups: Sequence[Sequence[str]], kind: str | None = None
    ) -> ChartStructure:
        """Build from named landmarks and charts given as lists of names.

        Args:
            landmarks: name -> vertex id, in landmark order.
            groups: charts as landmark names (3 each for sphere charts, 4 for a disk chart).
            kind: expected kind; checked against the group sizes when given.
        """
        names = tuple(landmarks)
        index = {n: k for k, n in enumerate(names)}
        unknown = sorted({n for g in groups for n in g} - set(index))
        if unknown:
            raise StructureError(f"charts use unknown landmark names {unknown}")
        out = cls(
            tuple(int(landmarks[n]) for n in names),
            tuple(tuple(index[n] for n in g) for g in groups),
            names,
        )
        if kind is not None and out.kind != kind:
            raise StructureError(f"structure declared {kind!r} but its charts make it {out.kind}")
        return out


def parse_charts(specs: Sequence[str]) -> tuple[tuple[int, ...], ...]:
    """Parse chart specs like ``"0,1,2"`` (triplet) or ``"0,1,2,3"`` (disk quadruplet).

    Raises:
        StructureError: a spec is not 3 or 4 comma-separated integers.
    """
    charts = []
    for spec in specs:
        try:
            chart = tuple(int(x) for x in spec.replace(" ", "").split(","))
        except ValueError:
            raise StructureError(
                f"triplet {spec!r} is not comma-separated integers like '0,1,2'"
            ) from None
        if len(chart) not in (3, 4):
            raise StructureError(
                f"triplet {spec!r} has {len(chart)} entries; give 3 (a,b,c: sphere chart, c the"
                " pi-cone) or 4 (a,b,c,d: disk chart, boundary landmarks in boundary order)"
            )
        charts.append(chart)
    return tuple(charts)
