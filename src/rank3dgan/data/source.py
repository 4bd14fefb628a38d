"""What every mesh source gives: a template with its chart structure, and sampled meshes.

A source is a small object with three methods (`template`, `sample`, `vertices`);
:mod:`rank3dgan.data.registry` maps the names used by ``rank3dgan prepare --source NAME`` to
factories.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Protocol

import numpy as np

from rank3dgan.charts.structure import ChartStructure as Structure
from rank3dgan.data.errors import SourceError


def load_structure_file(name: str) -> tuple[Structure, dict[str, Any]]:
    """A structure shipped in ``rank3dgan/data/structures/<name>.json``.

    Returns:
        The structure and the file's full dict (with its notes and measured numbers).
    """
    text = resources.files("rank3dgan.data").joinpath("structures", f"{name}.json").read_text()
    d = json.loads(text)
    key = "quadruplets" if d["kind"] == "disk" else "triplets"
    return Structure.from_names(d["landmarks"], d[key], d["kind"]), d


@dataclass(frozen=True)
class Template:
    """The mesh all of a source's meshes share (vertex correspondence), with its annotations."""

    verts: np.ndarray
    """(V, 3) float64 template positions, metres."""
    faces: np.ndarray
    """(F, 3) int64 faces."""
    structure: Structure
    """Landmarks and triplets (or the quadruplet)."""
    part_labels: np.ndarray
    """(V,) int8 part label per vertex, indices into `part_names`."""
    part_names: tuple[str, ...]
    """Names of the part labels."""
    chart_size: int = 64
    """Default chart resolution n (charts are n x n)."""


@dataclass(frozen=True)
class Samples:
    """Parameters of N meshes drawn from a source, with their ground-truth attributes."""

    params: np.ndarray
    """(N, Q) float64 parameters that `MeshSource.vertices` turns into meshes."""
    param_names: tuple[str, ...]
    """(Q,) names of the parameters."""
    attributes: np.ndarray
    """(N, A) float64 ground-truth attribute values (NaN where unknown)."""
    attribute_names: tuple[str, ...]
    """(A,) names, in the order asked for."""
    ends: np.ndarray | None = None
    """(N, A) int8: +1 sampled from the high end, −1 from the low end; None without ends."""
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    """Fixed comparisons (i (P,), j (P,), labels (P, A) int8) for sources that come with pairs."""
    attribute_units: tuple[str, ...] = ()
    """(A,) unit of each attribute (e.g. ``"phenotype"``, ``"degree"``)."""
    info: dict[str, Any] = field(default_factory=dict)
    """Extra provenance (sampling ranges, model version)."""
    pair_rows: np.ndarray | None = None
    """(P, A) int64 line of the pairs file each label of `pairs` came from (−1: not compared),
    so that a dropped answer can be named; None for sources without a file."""


class MeshSource(Protocol):
    """A source of meshes in vertex correspondence."""

    name: str
    attribute_names: tuple[str, ...]
    """Attributes this source can rank."""

    def template(self) -> Template:
        """The shared template mesh, structure and part labels."""
        ...

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        """Draw N meshes' parameters, ranked attributes at the ends of their ranges."""
        ...

    def vertices(self, params: np.ndarray) -> np.ndarray:
        """(B, Q) parameters -> (B, V, 3) float32 positions in metres."""
        ...


def check_attributes(requested: tuple[str, ...], available: tuple[str, ...], source: str) -> None:
    """Refuse unknown, duplicate or missing attribute names with a clear message."""
    if not requested:
        raise SourceError(f"source {source!r}: give at least one attribute of {available}")
    unknown = [a for a in requested if a not in available]
    if unknown:
        raise SourceError(
            f"source {source!r} has no attribute {', '.join(map(repr, unknown))}; "
            f"choose from {', '.join(available)}"
        )
    if len(set(requested)) != len(requested):
        raise SourceError(f"attributes repeated in {requested}")
