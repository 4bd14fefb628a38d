"""Landmark consistency layer (multi-chart GAN appendix; docs/architecture.md).

A landmark appears on several charts. After generation its copies disagree; the layer finds each
chart's scale s_k and translation t_k (3-vector) by batched least squares on the coincidence
equations ``s_k p_k + t_k = s_m p_m + t_m`` (every pair of copies of one landmark on two charts),
with one chart fixed (s_f = 1, t_f = 0; chosen at random on every training pass, as the
reference does) and a prior ``sqrt(gamma) s_k = sqrt(gamma) sigma_k / sigma_f`` that pulls each
scale toward the data's relative chart scale. Each copy is then moved to the consensus
(mean over copies of ``s_k p_k + t_k``), mapped back into its chart: ``(mu - t_k) / s_k``.
Only landmark pixels change.

Unlike the reference, the fixed chart is eliminated exactly (not a soft least-squares row), the
normal equations are solved in float64, and gamma is a plain constant (the reference's decay
never took effect).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence

import torch
from torch import Tensor, nn

Occurrence = tuple[int, int, int]
"""One copy of a landmark: (chart, pixel row, pixel col)."""


def triplet_landmark_pixels(
    triplets: Sequence[Sequence[Hashable]], chart_size: int
) -> dict[Hashable, list[Occurrence]]:
    """Where each landmark of sphere-type charts sits on the grid (docs/charts.md).

    Triplet (a, b, c) puts a at pixel (n/2, n/2), b at (0, 0) and c (the pi-cone) at both
    (n/2, 0) and (0, n/2), which the C4 symmetry identifies.

    Args:
        triplets: K triplets of landmark ids (any hashable: vertex ids or names).
        chart_size: n, even.

    Returns:
        For each landmark id, in order of first appearance, its (chart, row, col) occurrences.
    """
    if chart_size % 2:
        raise ValueError(f"chart size must be even, got {chart_size}")
    half = chart_size // 2
    pixels: dict[Hashable, list[Occurrence]] = {}
    for k, triplet in enumerate(triplets):
        if len(triplet) != 3:
            raise ValueError(f"triplet {k} has {len(triplet)} landmarks, expected 3: {triplet}")
        a, b, c = triplet
        pixels.setdefault(a, []).append((k, half, half))
        pixels.setdefault(b, []).append((k, 0, 0))
        pixels.setdefault(c, []).extend([(k, half, 0), (k, 0, half)])
    return pixels


class LandmarkStructure(nn.Module):
    """Index tables of a multi-chart landmark structure, as (non-persistent) buffers.

    The copies of one landmark on one chart form a *slot*: its value is the mean of its pixels
    and the layer writes one value to all of them. Landmarks seen on a single chart are dropped
    (they constrain nothing and are left untouched).

    Args:
        landmark_pixels: for each landmark, its (chart, row, col) occurrences; a mapping's values
            are used, e.g. the output of :func:`triplet_landmark_pixels`.
        num_charts: K.
        chart_size: n.

    Raises:
        ValueError: an index out of range, a pixel claimed by two landmarks, or a chart graph
            (charts linked by shared landmarks) that is not connected, which leaves the
            translations undetermined.
    """

    def __init__(
        self,
        landmark_pixels: Mapping[Hashable, Sequence[Occurrence]] | Sequence[Sequence[Occurrence]],
        num_charts: int,
        chart_size: int,
    ) -> None:
        super().__init__()
        groups = list(
            landmark_pixels.values() if isinstance(landmark_pixels, Mapping) else landmark_pixels
        )
        self.num_charts, self.chart_size = num_charts, chart_size
        slot_of: dict[tuple[int, int], int] = {}  # (landmark, chart) -> slot
        slot_chart, slot_landmark, pixel_flat, pixel_slot = [], [], [], []
        owner: dict[int, int] = {}
        landmark = 0
        for occurrences in groups:
            charts = {int(k) for k, _, _ in occurrences}
            if len(charts) < 2:
                continue
            for k, row, col in occurrences:
                if not (0 <= k < num_charts and 0 <= row < chart_size and 0 <= col < chart_size):
                    raise ValueError(
                        f"landmark occurrence {(k, row, col)} out of range for "
                        f"{num_charts} charts of size {chart_size}"
                    )
                flat = (k * chart_size + row) * chart_size + col
                if owner.setdefault(flat, landmark) != landmark:
                    raise ValueError(f"pixel {(k, row, col)} belongs to two landmarks")
                if flat in pixel_flat:
                    continue
                if (landmark, k) not in slot_of:
                    slot_of[(landmark, k)] = len(slot_chart)
                    slot_chart.append(k)
                    slot_landmark.append(landmark)
                pixel_flat.append(flat)
                pixel_slot.append(slot_of[(landmark, k)])
            landmark += 1
        pairs = [
            (i, j)
            for i in range(len(slot_chart))
            for j in range(i + 1, len(slot_chart))
            if slot_landmark[i] == slot_landmark[j]
        ]
        self._check_connected(num_charts, [(slot_chart[i], slot_chart[j]) for i, j in pairs])
        self.num_landmarks = landmark
        self.num_slots = len(slot_chart)
        long = torch.long
        self.register_buffer("slot_chart", torch.tensor(slot_chart, dtype=long), persistent=False)
        self.register_buffer(
            "slot_landmark", torch.tensor(slot_landmark, dtype=long), persistent=False
        )
        self.register_buffer("pixel_flat", torch.tensor(pixel_flat, dtype=long), persistent=False)
        self.register_buffer("pixel_slot", torch.tensor(pixel_slot, dtype=long), persistent=False)
        pair_tensor = torch.tensor(pairs, dtype=long).reshape(-1, 2)
        self.register_buffer("pair_a", pair_tensor[:, 0].contiguous(), persistent=False)
        self.register_buffer("pair_b", pair_tensor[:, 1].contiguous(), persistent=False)
        pixels_per_slot = [pixel_slot.count(i) for i in range(self.num_slots)]
        slots_per_landmark = [slot_landmark.count(i) for i in range(landmark)]
        self.register_buffer("pixels_per_slot", torch.tensor(pixels_per_slot), persistent=False)
        self.register_buffer(
            "slots_per_landmark", torch.tensor(slots_per_landmark), persistent=False
        )

    @classmethod
    def from_chart_structure(cls, structure: object, chart_size: int) -> LandmarkStructure:
        """Index tables of a :class:`rank3dgan.charts.structure.ChartStructure` at size n.

        Args:
            structure: a ChartStructure (anything with ``landmark_pixels(n)`` -> (M, 4) rows of
                (landmark, chart, row, col) and ``n_charts``).
            chart_size: n.

        Returns:
            The landmark structure.
        """
        pixels: dict[int, list[Occurrence]] = {}
        for landmark, k, row, col in structure.landmark_pixels(chart_size).tolist():
            pixels.setdefault(landmark, []).append((k, row, col))
        return cls(pixels, structure.n_charts, chart_size)

    @staticmethod
    def _check_connected(num_charts: int, edges: list[tuple[int, int]]) -> None:
        parent = list(range(num_charts))

        def root(k: int) -> int:
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        for a, b in edges:
            parent[root(a)] = root(b)
        components = {root(k) for k in range(num_charts)}
        if num_charts < 2 or len(components) > 1:
            raise ValueError(
                f"the landmark consistency layer needs >= 2 charts linked by shared landmarks; "
                f"got {num_charts} charts in {len(components)} connected group(s)"
            )

    def gather(self, charts: Tensor) -> Tensor:
        """Read the slot values (mean of each slot's pixels).

        Args:
            charts: shape (B, K, 3, n, n).

        Returns:
            Slot values, shape (B, S, 3).
        """
        pixels = _flatten_charts(charts)[:, :, self.pixel_flat]  # (B, 3, P)
        sums = pixels.new_zeros(pixels.shape[0], 3, self.num_slots)
        sums = sums.index_add(2, self.pixel_slot, pixels)  # (B, 3, S)
        return (sums / self.pixels_per_slot).transpose(1, 2)  # (B, S, 3)

    def scatter(self, charts: Tensor, slot_values: Tensor) -> Tensor:
        """Write each slot's value to all its pixels; other pixels are copied unchanged.

        Args:
            charts: shape (B, K, 3, n, n).
            slot_values: shape (B, S, 3).

        Returns:
            Charts, shape (B, K, 3, n, n).
        """
        flat = _flatten_charts(charts)  # (B, 3, K n n)
        values = slot_values[:, self.pixel_slot].transpose(1, 2)  # (B, 3, P)
        flat = flat.index_copy(2, self.pixel_flat, values.to(flat.dtype))
        batch, num_charts, _, n, _ = charts.shape
        return flat.reshape(batch, 3, num_charts, n, n).transpose(1, 2)  # (B, K, 3, n, n)


def _flatten_charts(charts: Tensor) -> Tensor:
    """(B, K, 3, n, n) -> (B, 3, K n n), chart-major then row-major pixel order."""
    batch, num_charts, channels, n, _ = charts.shape
    return charts.transpose(1, 2).reshape(batch, channels, num_charts * n * n)


def solve_scale_translation(
    slot_values: Tensor,
    structure: LandmarkStructure,
    fixed_chart: int,
    gamma: float,
    chart_std: Tensor,
) -> tuple[Tensor, Tensor]:
    """Batched least squares for per-chart scales and translations.

    Minimises ``sum_pairs |s_k p_a + t_k - s_m p_b - t_m|^2 + gamma sum_k (s_k - sigma_k /
    sigma_f)^2`` subject to s_f = 1, t_f = 0 (eliminated exactly), via the normal equations in
    float64. Differentiable in the slot values and in ``chart_std``.

    Args:
        slot_values: landmark slot values, shape (B, S, 3).
        structure: the landmark structure.
        fixed_chart: f, the chart whose scale is 1 and translation 0.
        gamma: weight of the scale prior (0 disables it; then the structure must be s-t rigid).
        chart_std: sigma_k, shape (K,) or (B, K).

    Returns:
        s, shape (B, K); t, shape (B, K, 3); in the dtype of ``slot_values``.
    """
    batch = slot_values.shape[0]
    num_charts = structure.num_charts
    if not 0 <= fixed_chart < num_charts:
        raise ValueError(f"fixed_chart must be in [0, {num_charts}), got {fixed_chart}")
    p = slot_values.double()
    one_a = nn.functional.one_hot(structure.slot_chart[structure.pair_a], num_charts).double()
    one_b = nn.functional.one_hot(structure.slot_chart[structure.pair_b], num_charts).double()
    # Coincidence rows (pair e, coordinate c): columns [s_1..s_K | t_1xyz .. t_Kxyz].
    p_a, p_b = p[:, structure.pair_a], p[:, structure.pair_b]  # (B, E, 3)
    a_scale = p_a[..., None] * one_a[:, None, :] - p_b[..., None] * one_b[:, None, :]  # (B,E,3,K)
    eye = torch.eye(3, dtype=p.dtype, device=p.device)
    a_shift = (one_a - one_b)[:, None, :, None] * eye[None, :, None, :]  # (E, 3, K, 3)
    rows = 3 * structure.pair_a.numel()
    a_coinc = torch.cat(
        (
            a_scale.reshape(batch, rows, num_charts),
            a_shift.reshape(1, rows, 3 * num_charts).expand(batch, -1, -1),
        ),
        dim=2,
    )  # (B, 3E, 4K)
    b_coinc = p.new_zeros(batch, rows)
    # Scale prior rows: sqrt(gamma) s_k = sqrt(gamma) sigma_k / sigma_f.
    std = chart_std.to(p).expand(batch, num_charts)  # (B, K)
    root = math.sqrt(gamma)
    a_prior = torch.cat(
        (
            root * torch.eye(num_charts, dtype=p.dtype, device=p.device),
            p.new_zeros(num_charts, 3 * num_charts),
        ),
        dim=1,
    ).expand(batch, -1, -1)  # (B, K, 4K)
    b_prior = root * std / std[:, fixed_chart : fixed_chart + 1]  # (B, K)
    a_full = torch.cat((a_coinc, a_prior), dim=1)  # (B, R, 4K)
    b_full = torch.cat((b_coinc, b_prior), dim=1)  # (B, R)
    # Eliminate s_f = 1 and t_f = 0.
    fixed = [fixed_chart] + [num_charts + 3 * fixed_chart + c for c in range(3)]
    keep = [i for i in range(4 * num_charts) if i not in fixed]
    keep_index = torch.tensor(keep, device=p.device)
    b_reduced = b_full - a_full[:, :, fixed_chart]  # (B, R)
    a_reduced = a_full[:, :, keep_index]  # (B, R, 4K - 4)
    normal = a_reduced.transpose(1, 2) @ a_reduced  # (B, 4K-4, 4K-4)
    rhs = (a_reduced.transpose(1, 2) @ b_reduced[..., None])[..., 0]  # (B, 4K-4)
    solution = torch.linalg.solve(normal, rhs)  # (B, 4K-4)
    unknowns = p.new_zeros(batch, 4 * num_charts)
    unknowns[:, fixed_chart] = 1.0
    unknowns = unknowns.index_copy(1, keep_index, solution)  # (B, 4K)
    scale = unknowns[:, :num_charts].to(slot_values.dtype)  # (B, K)
    shift = unknowns[:, num_charts:].reshape(batch, num_charts, 3).to(slot_values.dtype)
    return scale, shift


def landmark_consensus(
    slot_values: Tensor, structure: LandmarkStructure, scale: Tensor, shift: Tensor
) -> Tensor:
    """Move every slot to its landmark's consensus, expressed in the slot's own chart.

    Args:
        slot_values: p, shape (B, S, 3).
        structure: the landmark structure.
        scale: s, shape (B, K).
        shift: t, shape (B, K, 3).

    Returns:
        New slot values (mu_l - t_k) / s_k, shape (B, S, 3).
    """
    s = scale[:, structure.slot_chart, None]  # (B, S, 1)
    t = shift[:, structure.slot_chart]  # (B, S, 3)
    aligned = s * slot_values + t  # (B, S, 3)
    sums = aligned.new_zeros(aligned.shape[0], structure.num_landmarks, 3)
    sums = sums.index_add(1, structure.slot_landmark, aligned)  # (B, L, 3)
    mean = sums / structure.slots_per_landmark[:, None]  # (B, L, 3)
    return (mean[:, structure.slot_landmark] - t) / s  # (B, S, 3)


class LandmarkConsistency(nn.Module):
    """Make generated charts agree on their shared landmarks (see the module docstring).

    Args:
        structure: landmark structure of the K charts.
        gamma: weight of the scale prior (reference: 10).
        chart_std: sigma_k, the data's per-chart std, shape (K,); ones when unknown. Stored as a
            persistent buffer so checkpoints keep it.
        start_epoch: the layer is inactive (identity) before this epoch; see :meth:`set_epoch`.
    """

    def __init__(
        self,
        structure: LandmarkStructure,
        gamma: float = 10.0,
        chart_std: Tensor | None = None,
        start_epoch: int = 0,
    ) -> None:
        super().__init__()
        if gamma < 0:
            raise ValueError(f"gamma must be >= 0, got {gamma}")
        self.structure = structure
        self.gamma = float(gamma)
        self.start_epoch = int(start_epoch)
        self.active = self.start_epoch <= 0
        std = torch.ones(structure.num_charts) if chart_std is None else chart_std
        if std.shape != (structure.num_charts,):
            raise ValueError(
                f"chart_std must have shape ({structure.num_charts},), got {tuple(std.shape)}"
            )
        self.register_buffer("chart_std", std.detach().clone().float())

    def set_epoch(self, epoch: int) -> None:
        """Switch the layer on from ``start_epoch`` (0-based epochs) on."""
        self.active = epoch >= self.start_epoch

    def align(
        self,
        charts: Tensor,
        chart_std: Tensor | None = None,
        fixed_chart: int | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Run the layer (even if inactive) and also return the fitted scales and translations.

        Args:
            charts: shape (B, K, 3, n, n).
            chart_std: per-sample sigma_k, shape (B, K) (e.g. from a generated global scale);
                the stored buffer when None.
            fixed_chart: the chart held fixed; random in training mode and 0 in eval mode when
                None.

        Returns:
            charts (B, K, 3, n, n); s (B, K); t (B, K, 3).
        """
        if fixed_chart is None:
            num_charts = self.structure.num_charts
            fixed_chart = int(torch.randint(num_charts, ())) if self.training else 0
        std = self.chart_std if chart_std is None else chart_std
        slots = self.structure.gather(charts)  # (B, S, 3)
        scale, shift = solve_scale_translation(slots, self.structure, fixed_chart, self.gamma, std)
        moved = landmark_consensus(slots, self.structure, scale, shift)  # (B, S, 3)
        return self.structure.scatter(charts, moved), scale, shift

    def forward(
        self,
        charts: Tensor,
        chart_std: Tensor | None = None,
        fixed_chart: int | None = None,
    ) -> Tensor:
        """Apply the layer when active, else return the charts unchanged.

        Args:
            charts: shape (B, K, 3, n, n).
            chart_std: per-sample sigma_k, shape (B, K), or None for the stored buffer.
            fixed_chart: see :meth:`align`.

        Returns:
            Charts, shape (B, K, 3, n, n).
        """
        if not self.active:
            return charts
        return self.align(charts, chart_std, fixed_chart)[0]

    def extra_repr(self) -> str:
        return f"gamma={self.gamma}, start_epoch={self.start_epoch}, active={self.active}"
