"""Slider control of any system, measured on its output meshes only, so that Rank3DGAN, the
linear anchor, the voxel GAN and AtlasNet stand in one table.

Every number here needs no correspondence with the template: extents, volume and the arm
measures of ``rank3dgan.evaluation.shapes``, and the nearest real mesh by Chamfer distance on
surface samples. Where a system's meshes share the template's faces, the ridge estimator of an
attribute without a geometric measure (a smile) is used as well.

    report = evaluate_system(model, dataset)       # model: any object with mesh_list(z, r)
    report["control"]["weight"]["effect_sd"], report["nearest_real"]["ratio"]

Effect and leakage follow ``slider_effect``: per attribute, ``sweeps`` codes z with r swept
from -1 to 1 in ``steps`` values (the other attributes at 0). The nearest-real ratio is the
mean Chamfer distance (mm) from ``samples`` random G(z, r) to their nearest training mesh over
the same for held-out real meshes.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rank3dgan.evaluation.estimators import RidgeEstimator
from rank3dgan.evaluation.measures import MEASURE_OF, slider_effect
from rank3dgan.evaluation.registry import EvaluationError
from rank3dgan.evaluation.shapes import calibrate_neck_ratio, shape_measures
from rank3dgan.geometry.pointcloud import surface_points
from rank3dgan.trained.checkpoint import CheckpointFile

Mesh = tuple[np.ndarray, np.ndarray]
Cloud = tuple[np.ndarray, np.ndarray]
MM = 1000.0
COARSE = 512
"""Points per cloud for the shortlist."""


@dataclass(frozen=True)
class SystemEvalConfig:
    """Sizes of a mesh-level evaluation."""

    sweeps: int = 16
    """Codes z per attribute sweep."""
    steps: int = 7
    """r values per sweep, from -1 to 1."""
    samples: int = 32
    """Random (z, r) meshes for the nearest-real ratio."""
    points: int = 10_000
    """Surface samples per mesh for the Chamfer distance."""
    reference: int = 200
    """Training meshes the nearest real mesh is searched among (and the measures' real SDs)."""
    holdout: int = 32
    """Held-out meshes whose nearest training mesh sets the ratio's unit."""
    shortlist: int = 5
    """Candidates (by a 512-point Chamfer) re-ranked at full resolution."""
    seed: int = 0


class TemplateSystem:
    """A model with ``meshes(z, r)`` on shared ``faces`` (a Rank3DGAN ``TrainedModel``) seen
    as a system: ``mesh_list`` and ``fixed_topology``."""

    fixed_topology = True

    def __init__(self, model: Any, kind: str = "rank3dgan") -> None:
        self.model, self.kind = model, kind
        self.attribute_names = tuple(model.attribute_names)
        self.faces = model.faces

    def sample_latents(self, count: int, seed: int | None = None) -> torch.Tensor:
        return self.model.sample_latents(count, seed=seed)

    def mesh_list(self, z: torch.Tensor, r: torch.Tensor) -> list[Mesh]:
        return [(v, self.faces) for v in self.model.meshes(z, r).cpu().numpy()]


def as_system(model: Any) -> Any:
    """A baseline as it is; anything else with ``meshes`` wrapped in ``TemplateSystem``."""
    return model if hasattr(model, "mesh_list") else TemplateSystem(model)


def chamfer_nearest(
    queries: Sequence[Cloud], references: Sequence[Cloud], shortlist: int = 5
) -> np.ndarray:
    """Chamfer distance from each query mesh to its nearest reference mesh, in mm.

    A mesh is a pair of surface samples (points (P, 3), dense (10 P, 3)). The distance of A and
    B is (mean over A's points of the distance to B's dense sample + the same from B to A) / 2:
    the dense side makes the sampling's own contribution small (a mesh against a second sample
    of itself: ``sampling_floor_mm``). Candidates are shortlisted by the same distance on
    512-point subsets, then re-ranked with every point.

    Args:
        queries: Q meshes as (points, dense) in metres.
        references: R meshes as (points, dense), with the same number of points each.
        shortlist: candidates re-ranked per query.

    Returns:
        (Q,) mm; NaN for an empty query.
    """
    from scipy.spatial import cKDTree

    def coarse(p: np.ndarray) -> torch.Tensor:
        step = max(1, len(p) // COARSE)
        return torch.from_numpy(np.ascontiguousarray(p[::step][:COARSE], dtype=np.float32))

    if len({len(coarse(p)) for p, _ in references}) != 1:
        raise EvaluationError("reference clouds must hold the same number of points")
    refs_coarse = torch.stack([coarse(p) for p, _ in references])  # (R, c, 3)
    trees: dict[int, cKDTree] = {}
    out = np.full(len(queries), np.nan)
    for q, (pts, dense) in enumerate(queries):
        if len(pts) == 0:
            continue
        a = coarse(pts)
        approx = []
        for s in range(0, len(refs_coarse), 32):
            block = refs_coarse[s : s + 32]
            d = torch.cdist(a.expand(len(block), -1, -1), block)
            approx.append(d.min(2).values.mean(1) + d.min(1).values.mean(1))
        tree_q = cKDTree(dense)
        best = np.inf
        for r in torch.argsort(torch.cat(approx))[:shortlist].tolist():
            if r not in trees:
                trees[r] = cKDTree(references[r][1])
            d_ab = trees[r].query(pts)[0].mean()
            d_ba = tree_q.query(references[r][0])[0].mean()
            best = min(best, (d_ab + d_ba) / 2)
        out[q] = best * MM
    return out


def _clouds(meshes: Sequence[Mesh], count: int, seed: int) -> list[Cloud]:
    """(points (count, 3), dense (10 count, 3)) surface samples per mesh (empty ones: empty)."""
    out = []
    for m, (v, f) in enumerate(meshes):
        if len(v) == 0 or len(f) == 0:
            out.append((np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)))
            continue
        rng = np.random.default_rng(seed + m)
        out.append((surface_points(v, f, count, rng), surface_points(v, f, 10 * count, rng)))
    return out


def evaluate_system(
    model: Any,
    dataset: Any,
    config: SystemEvalConfig = SystemEvalConfig(),
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Slider effect, leakage and the Chamfer nearest-real ratio of a system's output meshes.

    Args:
        model: a baseline model or a Rank3DGAN ``TrainedModel`` (see ``as_system``).
        dataset: the ``rank3dgan.data.Dataset`` it was trained on.
        config: sizes and seed.
        log: optional progress callback.

    Returns:
        A JSON-able dict: ``control`` (per attribute: effect_sd, ends, leakage, effect_measure),
        ``nearest_real`` (generated_mm, holdout_mm, ratio), ``generation_seconds_per_mesh``,
        ``measures`` (the measure names and how they were taken), ``seconds``.

    Raises:
        EvaluationError: no held-out meshes, or a model whose attributes the dataset lacks.
    """
    start = time.perf_counter()
    say = log or (lambda _line: None)
    system = as_system(model)
    names = tuple(system.attribute_names)
    missing = [n for n in names if n not in dataset.attribute_names]
    if missing:
        raise EvaluationError(f"{dataset.path}: has no attribute {missing[0]!r} of the model")
    rng = np.random.default_rng(config.seed)
    train = np.flatnonzero(dataset.mesh_split == 0)
    holdout = np.flatnonzero(dataset.mesh_split == 1)
    if len(holdout) < 2:
        raise EvaluationError(f"{dataset.path}: needs held-out meshes (prepare with --holdout)")
    train = np.sort(rng.choice(train, min(config.reference, len(train)), replace=False))
    holdout = np.sort(rng.choice(holdout, min(config.holdout, len(holdout)), replace=False))
    faces = np.asarray(dataset.faces)
    real_train = np.asarray(dataset.verts[train], dtype=np.float64)
    real_holdout = np.asarray(dataset.verts[holdout], dtype=np.float64)
    template_meshes = bool(getattr(system, "fixed_topology", False))
    measure = Measures.of(dataset, names, train, real_train, template_meshes)
    say(f"measuring {len(train)} real meshes")
    real = measure([(v, faces) for v in real_train], template=True)
    real_truth = {n: dataset.attributes[train, dataset.attribute_names.index(n)] for n in names}

    report: dict[str, Any] = {
        "system": getattr(system, "kind", "rank3dgan"),
        "attributes": list(names),
        "config": asdict(config),
        "measures": {
            "names": sorted(real),
            "volume": "exact for closed meshes; occupancy of the sealed surface samples otherwise",
            "arms": f"geodesic hand tips, neck at {measure.neck_ratio:.3f} of the head top"
            if measure.arms
            else None,
        },
        "control": {},
    }
    gen_seconds, gen_count = 0.0, 0
    for a, name in enumerate(names):
        z = system.sample_latents(config.sweeps, seed=config.seed)
        values = torch.linspace(-1, 1, config.steps)
        r = torch.zeros(config.sweeps * config.steps, len(names))
        r[:, a] = values.repeat(config.sweeps)
        t = time.perf_counter()
        meshes = system.mesh_list(z.repeat_interleave(config.steps, 0), r.to(z.device))
        gen_seconds += time.perf_counter() - t
        gen_count += len(meshes)
        say(f"{name}: measuring {len(meshes)} sweep meshes")
        swept = measure(meshes, template_meshes)
        report["control"][name] = control_entry(name, swept, real, real_truth[name], config)

    # Nearest real by Chamfer: random samples, and held-out meshes for the unit.
    z = system.sample_latents(config.samples, seed=config.seed + 1)
    g = torch.Generator().manual_seed(config.seed + 1)
    r = torch.rand(config.samples, len(names), generator=g) * 2 - 1
    t = time.perf_counter()
    samples = system.mesh_list(z, r.to(z.device))
    gen_seconds += time.perf_counter() - t
    gen_count += len(samples)
    say("nearest real by Chamfer")
    real_meshes = ([(v, faces) for v in real_train], [(v, faces) for v in real_holdout])
    report["nearest_real"] = chamfer_report(samples, *real_meshes, config)
    report["generation_seconds_per_mesh"] = gen_seconds / max(gen_count, 1)
    report["seconds"] = time.perf_counter() - start
    return report


@dataclass(frozen=True)
class Measures:
    """The measures meshes are judged by: ``shape_measures`` (extents, volume on a body, the
    arms when the dataset ranks them) and, on meshes that share the template, the ridge
    estimator of each attribute (``ridge NAME``)."""

    names: tuple[str, ...]
    """The model's attributes, in r's order."""
    body: bool
    """Closed (sphere-chart) meshes: volume is measured."""
    arms: bool
    """A body dataset with ``raised_arms`` and a ``neck_back`` landmark: arm measures too."""
    neck_ratio: float
    """Neck height / head-top height above the soles (``calibrate_neck_ratio``; 0.83 without
    the arm measures)."""
    ridge: RidgeEstimator | None
    """Fitted where meshes share the template and an attribute has no geometric measure."""

    @classmethod
    def of(
        cls,
        dataset: Any,
        names: tuple[str, ...],
        train: np.ndarray,
        real_train: np.ndarray,
        template_meshes: bool,
    ) -> Measures:
        """The measures of a dataset, fitted on its training meshes ``train`` (T,) whose
        vertices are ``real_train`` (T, V, 3)."""
        faces = np.asarray(dataset.faces)
        body = dataset.structure.kind == "sphere"
        lm = dict(zip(dataset.structure.landmark_names, dataset.structure.landmarks, strict=True))
        arms = body and "neck_back" in lm and ("raised_arms" in dataset.attribute_names)
        neck_ratio = calibrate_neck_ratio(real_train[:24], faces, lm["neck_back"]) if arms else 0.83
        ridge = None
        if template_meshes and any(MEASURE_OF.get(n) is None for n in names):
            cols = [dataset.attribute_names.index(n) for n in names]
            ridge = RidgeEstimator.fit(real_train, dataset.attributes[train][:, cols], list(names))
        return cls(names, body, arms, neck_ratio, ridge)

    def __call__(self, meshes: Sequence[Mesh], template: bool) -> dict[str, np.ndarray]:
        """Measure name -> (M,) values of the meshes (the ridge ones with ``template``)."""
        out = shape_measures(meshes, arms=self.arms, neck_ratio=self.neck_ratio)
        if not self.body:
            out.pop("volume")
        if template and self.ridge is not None:
            pred = self.ridge.predict(np.stack([v for v, _ in meshes]))
            for q, name in enumerate(self.names):
                out[f"ridge {name}"] = pred[:, q]
        return out


def control_entry(
    name: str,
    swept: dict[str, np.ndarray],
    real: dict[str, np.ndarray],
    truth: np.ndarray,
    config: SystemEvalConfig,
) -> dict[str, Any]:
    """One attribute's row of ``control``: its slider's effect and leakage (``slider_effect``)
    on the sweep meshes' measures ``swept`` (sweeps * steps,) per name, against the real
    meshes' ``real`` and their attribute values ``truth`` (T,)."""
    target = MEASURE_OF.get(name) if MEASURE_OF.get(name) in swept else None
    if target is None and f"ridge {name}" in swept:
        target = f"ridge {name}"
    entry: dict[str, Any] = {"effect_measure": target}
    if target is None:
        entry["note"] = (
            "no independent measure of this attribute without the template's"
            " correspondence: effect not measured"
        )
    else:
        grid = {k: v.reshape(config.sweeps, config.steps) for k, v in swept.items()}
        keep = np.isfinite(grid[target]).all(axis=1)
        for v in grid.values():
            keep &= np.isfinite(v).all(axis=1)
        entry["sweeps_measured"] = int(keep.sum())
        if keep.sum() >= 2:
            others = {k: v[keep] for k, v in grid.items() if k != target}
            entry.update(
                slider_effect(
                    grid[target][keep], others, real[target], {k: real[k] for k in others}, truth
                )
            )
    entry["sweep_means"] = {
        k: np.nanmean(v.reshape(config.sweeps, -1), 0).tolist() for k, v in swept.items()
    }
    return entry


def chamfer_report(
    samples: Sequence[Mesh],
    train_meshes: Sequence[Mesh],
    holdout_meshes: Sequence[Mesh],
    config: SystemEvalConfig,
) -> dict[str, Any]:
    """``nearest_real``: the mean Chamfer distance (mm) from generated meshes to their nearest
    training mesh, over the same for held-out meshes, and the sampling floor."""
    ref_clouds = _clouds(train_meshes, config.points, config.seed)
    gen_near = chamfer_nearest(_clouds(samples, config.points, 7), ref_clouds, config.shortlist)
    hold_clouds = _clouds(holdout_meshes, config.points, 11)
    hold_near = chamfer_nearest(hold_clouds, ref_clouds, config.shortlist)
    floor = chamfer_nearest(hold_clouds, _clouds(holdout_meshes, config.points, 13), 1)
    return {
        "generated_mm": float(np.nanmean(gen_near)),
        "holdout_mm": float(np.mean(hold_near)),
        "ratio": float(np.nanmean(gen_near) / max(np.mean(hold_near), 1e-12)),
        "sampling_floor_mm": float(np.mean(floor)),
        "empty_meshes": int(np.isnan(gen_near).sum()),
        "metric": f"Chamfer on {config.points} surface points, mean of both directions"
        " (sampling_floor_mm: a held-out mesh against its own second sample)",
    }


def evaluate_baseline(
    checkpoint: str | os.PathLike | CheckpointFile,
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    device: str = "cpu",
    config: SystemEvalConfig = SystemEvalConfig(),
    n_samples: int | None = None,
) -> dict[str, Any]:
    """``evaluate`` for a baseline checkpoint: ``evaluate_system`` on its dataset, written to
    ``out_dir/results.json`` when given (atomically).

    Raises:
        BaselineError: not a baseline checkpoint. EvaluationError: a dataset that does not fit.
    """
    from rank3dgan.baselines import load_baseline
    from rank3dgan.data import load_dataset

    if n_samples is not None:  # `evaluate --samples N`: N random meshes and N codes per sweep
        config = SystemEvalConfig(**{**asdict(config), "samples": n_samples, "sweeps": n_samples})
    model = load_baseline(checkpoint, device)
    path = checkpoint.path if isinstance(checkpoint, CheckpointFile) else checkpoint
    report = {"checkpoint": str(path), "data": str(data_dir)}
    report.update(evaluate_system(model, load_dataset(data_dir), config))
    if out_dir is not None:
        from rank3dgan.atomic import atomic_path

        path = Path(out_dir) / "results.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(report, indent=2) + "\n")
        report["report"] = str(path)
    return report


def summary_lines(report: dict[str, Any]) -> list[str]:
    """One line per attribute and one for the nearest-real ratio of an ``evaluate_system``
    report."""
    lines = []
    for name, e in report["control"].items():
        if e.get("effect_sd") is None:
            lines.append(f"{name}: {e.get('note', 'not measured')}")
            continue
        leak = ", ".join(f"{k} {v['leakage']:.2f}" for k, v in e["leakage"].items())
        lines.append(
            f"{name}: effect {e['effect_sd']:+.2f} SD of {e['effect_measure']}; leakage {leak}"
        )
    near = report["nearest_real"]
    lines.append(
        f"nearest real (Chamfer) {near['generated_mm']:.1f} mm vs held-out {near['holdout_mm']:.1f}"
        f" mm: ratio {near['ratio']:.2f} (sampling floor {near['sampling_floor_mm']:.1f} mm);"
        f" {report['generation_seconds_per_mesh'] * 1000:.0f} ms per mesh"
    )
    return lines
