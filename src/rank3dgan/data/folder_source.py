"""``folder``: meshes in vertex correspondence (OBJ/PLY) plus a pairs CSV.

Layout::

    DIR/*.obj | *.ply      the meshes, sorted by file name; all share the first one's faces
    DIR/pairs.csv          header ``more,less,attribute``; more/less are file names or stems;
                           optional: without it the dataset has meshes only, to collect
                           answers for (``rank3dgan label``, then ``rank3dgan pairs add``)
    DIR/structure.json     landmarks and triplets (user_structure.read_structure_json); may be
                           left out when the meshes have a built-in template's topology
    DIR/labels.npy         optional (V,) int part labels
"""

from __future__ import annotations

import csv
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rank3dgan.data.builtin_topology import (
    BUILTIN_TOPOLOGIES,
    builtin_template,
    match_builtin_topology,
)
from rank3dgan.data.errors import DatasetError, DatasetWarning, SourceError
from rank3dgan.data.source import Samples, Template, check_attributes
from rank3dgan.data.user_structure import read_structure_json

MESH_SUFFIXES = (".obj", ".ply")
STRUCTURE_FILE = "structure.json"


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces, in file order (no merging).

    ``maintain_order`` keeps an OBJ's vertices as written even where texture coordinates
    differ across a seam (without it trimesh splits and reorders them, and landmark ids and
    the correspondence between files would no longer hold).
    """
    import trimesh

    try:
        mesh = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    except Exception as e:  # trimesh raises many types on bad files
        raise DatasetError(f"{path}: unreadable mesh ({e})") from e
    verts = np.asarray(mesh.vertices, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    if verts.ndim != 2 or len(verts) == 0 or len(faces) == 0:
        raise DatasetError(f"{path}: no triangles found")
    if not np.isfinite(verts).all():
        raise DatasetError(f"{path}: NaN or inf coordinates")
    return verts, faces


def mesh_files(root: Path) -> list[Path]:
    """The meshes of a folder source, sorted by name (the first is the template).

    Raises:
        DatasetError: not a folder, or no .obj / .ply in it.
    """
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder of meshes")
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise DatasetError(f"{root}: no .obj or .ply meshes")
    return files


@dataclass(frozen=True)
class PairsTable:
    """A pairs CSV merged into one row per unordered pair, with the lines behind each label."""

    i: np.ndarray
    """(P,) int64 first mesh, i < j."""
    j: np.ndarray
    """(P,) int64 second mesh."""
    labels: np.ndarray
    """(P, A) int8: 1 = i has more, 0 = less, −1 = not compared."""
    attributes: tuple[str, ...]
    """(A,) attribute names in first-seen order."""
    rows: np.ndarray
    """(P, A) int64 CSV line of each label (the header is line 1), −1 where not compared."""
    repeats: tuple[tuple[int, int], ...]
    """(line, earlier line) of every row that repeats an earlier row's answer."""


def read_pairs_table(path: Path, names: list[str]) -> PairsTable:
    """Comparisons ``more,less,attribute`` merged into one row per unordered pair.

    Args:
        path: the CSV.
        names: mesh file names, index order.

    Raises:
        DatasetError: missing columns, unknown mesh, a pair compared both ways.
    """
    index = {n: k for k, n in enumerate(names)} | {Path(n).stem: k for k, n in enumerate(names)}
    if not path.exists():
        raise DatasetError(f"{path}: pairs CSV missing (header more,less,attribute)")
    rows = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or not {"more", "less", "attribute"} <= set(reader.fieldnames):
            raise DatasetError(f"{path}: header must be more,less,attribute")
        for row in reader:
            line = reader.line_num  # the file's line (header: 1), also past quoted newlines
            more, less, attr = row["more"].strip(), row["less"].strip(), row["attribute"].strip()
            for m in (more, less):
                if m not in index:
                    raise DatasetError(f"{path}:{line}: unknown mesh {m!r}")
            if index[more] == index[less] or not attr:
                raise DatasetError(f"{path}:{line}: a mesh compared with itself or no attribute")
            rows.append((index[more], index[less], attr, line))
    if not rows:
        raise DatasetError(f"{path}: no comparisons")
    attrs = tuple(dict.fromkeys(r[2] for r in rows))
    table: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    repeats = []
    for more, less, attr, line in rows:
        key = (min(more, less), max(more, less))
        lab, src = table.setdefault(
            key, (np.full(len(attrs), -1, np.int8), np.full(len(attrs), -1, np.int64))
        )
        value = 1 if more == key[0] else 0
        a = attrs.index(attr)
        if lab[a] not in (-1, value):
            raise DatasetError(
                f"{path}: meshes {names[key[0]]}, {names[key[1]]} compared both ways"
                f" (lines {src[a]} and {line})"
            )
        if lab[a] == value:
            repeats.append((line, int(src[a])))
            continue
        lab[a], src[a] = value, line
    keys = sorted(table)
    return PairsTable(
        i=np.array([k[0] for k in keys], np.int64),
        j=np.array([k[1] for k in keys], np.int64),
        labels=np.stack([table[k][0] for k in keys]),
        attributes=attrs,
        rows=np.stack([table[k][1] for k in keys]),
        repeats=tuple(repeats),
    )


def read_pairs_csv(
    path: Path, names: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    """`read_pairs_table` without the line numbers.

    Returns:
        i, j (P,) int64 with i < j, labels (P, A) int8 and the attribute names (first-seen
        order).
    """
    t = read_pairs_table(path, names)
    return t.i, t.j, t.labels, t.attributes


def _missing_structure(path: Path, root: Path, n_verts: int, n_faces: int) -> DatasetError:
    return DatasetError(
        f"{path}: structure file missing, and the meshes ({n_verts} vertices, {n_faces} faces)"
        f" have no built-in template's topology ({', '.join(BUILTIN_TOPOLOGIES)}); propose one"
        f" with 'rank3dgan structure propose {root} --out {path}', look at its picture, then"
        " prepare again (docs/own-data.md)"
    )


@dataclass(frozen=True)
class FolderSource:
    """User meshes in correspondence with their comparisons."""

    path: str
    """The folder."""
    pairs: str = "pairs.csv"
    """CSV file name inside the folder."""
    structure: str = "structure.json"
    """Structure file name inside the folder."""
    scale: float = 1.0
    """Multiplier from file units to metres (e.g. 0.001 for millimetres)."""
    name: str = "folder"
    _files: list[Path] = field(default_factory=list, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._files.extend(mesh_files(Path(self.path)))

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return self._pairs().attributes

    def _pairs(self) -> PairsTable:
        path = Path(self.path) / self.pairs
        if not path.exists() and self.pairs == "pairs.csv":
            # Meshes only, no answers yet: a dataset with no ranked attribute, to collect
            # answers for (`rank3dgan label`, then `rank3dgan pairs add`).
            empty = np.zeros(0, np.int64)
            return PairsTable(
                empty, empty, np.zeros((0, 0), np.int8), (), np.zeros((0, 0), np.int64), ()
            )
        return read_pairs_table(path, [p.name for p in self._files])

    def template(self) -> Template:
        """The first mesh with its structure: the structure file's, else a built-in one.

        Without a structure file, meshes with a built-in template's topology (same vertex
        count, identical faces) take that template's structure, part labels and chart size,
        and a `DatasetWarning` says so.
        """
        root = Path(self.path)
        verts, faces = read_mesh(self._files[0])
        structure_path = root / self.structure
        builtin = None
        if structure_path.exists() or self.structure != STRUCTURE_FILE:
            structure = read_structure_json(structure_path, len(verts))
        else:
            name = match_builtin_topology(len(verts), faces)
            if name is None:
                raise _missing_structure(structure_path, root, len(verts), len(faces))
            builtin = builtin_template(name)
            structure = builtin.structure
            warnings.warn(
                f"{structure_path} is missing; using the {name} structure: the meshes share its"
                f" topology ({len(verts)} vertices, {len(faces)} faces)",
                DatasetWarning,
                stacklevel=2,
            )
        labels_path = root / "labels.npy"
        if labels_path.exists():
            labels = np.load(labels_path, allow_pickle=False).astype(np.int8)
            if labels.shape != (len(verts),):
                raise DatasetError(f"{labels_path}: shape {labels.shape}, expected ({len(verts)},)")
            names = tuple(f"part{k}" for k in range(int(labels.max()) + 1))
        elif builtin is not None:
            labels, names = builtin.part_labels, builtin.part_names
        else:
            labels, names = np.zeros(len(verts), np.int8), ("surface",)
        chart_size = 64 if builtin is None else builtin.chart_size
        return Template(verts * self.scale, faces, structure, labels, names, chart_size)

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        if n not in (None, len(self._files)):
            raise SourceError(f"folder {self.path} holds {len(self._files)} meshes, not {n}")
        table = self._pairs()
        names = table.attributes
        attributes = tuple(attributes) or names
        if attributes or names:  # a folder without answers yet ranks nothing
            check_attributes(attributes, names, self.name)
        columns = [names.index(a) for a in attributes]
        labels, rows = table.labels[:, columns], table.rows[:, columns]
        keep = (labels >= 0).any(axis=1)
        if table.repeats:
            warnings.warn(_repeats_message(self.pairs, table.repeats), DatasetWarning, stacklevel=2)
        n_files = len(self._files)
        return Samples(
            params=np.arange(n_files, dtype=np.float64)[:, None],
            param_names=("file_index",),
            attributes=np.full((n_files, len(attributes)), np.nan),
            attribute_names=attributes,
            pairs=(table.i[keep], table.j[keep], labels[keep]),
            info={"files": [p.name for p in self._files], "pairs_file": self.pairs},
            pair_rows=rows[keep],
        )

    def vertices(self, params: np.ndarray) -> np.ndarray:
        ref_verts, ref_faces = read_mesh(self._files[0])
        out = []
        for k in params[:, 0].astype(int):
            verts, faces = read_mesh(self._files[k])
            if len(verts) != len(ref_verts) or not np.array_equal(faces, ref_faces):
                raise DatasetError(
                    f"{self._files[k]}: {len(verts)} vertices / {len(faces)} faces, not in "
                    f"correspondence with {self._files[0].name}; meshes must share one topology"
                )
            out.append(verts * self.scale)
        return np.stack(out).astype(np.float32)


def _repeats_message(csv_name: str, repeats: tuple[tuple[int, int], ...]) -> str:
    listed = ", ".join(f"line {line} repeats line {first}" for line, first in repeats)
    return (
        f"{len(repeats)} rows of {csv_name} repeat an earlier answer (same meshes, attribute and"
        f" order); a pair keeps one label per attribute, so each counts once: {listed}"
    )
