"""``folder``: meshes in vertex correspondence (OBJ/PLY) plus a pairs CSV.

Layout::

    DIR/*.obj | *.ply      the meshes, sorted by file name; all share the first one's faces
    DIR/pairs.csv          header ``more,less,attribute``; more/less are file names or stems
    DIR/structure.json     landmarks and triplets (user_structure.read_structure_json)
    DIR/labels.npy         optional (V,) int part labels
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rank3dgan.data.errors import DatasetError, SourceError
from rank3dgan.data.source import Samples, Template, check_attributes
from rank3dgan.data.user_structure import read_structure_json

MESH_SUFFIXES = (".obj", ".ply")


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces, in file order (no merging)."""
    import trimesh

    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as e:  # trimesh raises many types on bad files
        raise DatasetError(f"{path}: unreadable mesh ({e})") from e
    verts = np.asarray(mesh.vertices, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    if verts.ndim != 2 or len(verts) == 0 or len(faces) == 0:
        raise DatasetError(f"{path}: no triangles found")
    if not np.isfinite(verts).all():
        raise DatasetError(f"{path}: NaN or inf coordinates")
    return verts, faces


def read_pairs_csv(
    path: Path, names: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    """Comparisons ``more,less,attribute`` merged into one row per unordered pair.

    Args:
        path: the CSV.
        names: mesh file names, index order.

    Returns:
        i, j (P,) int64 with i < j, labels (P, A) int8 and the attribute names (first-seen
        order).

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
        for line, row in enumerate(reader, start=2):
            more, less, attr = row["more"].strip(), row["less"].strip(), row["attribute"].strip()
            for m in (more, less):
                if m not in index:
                    raise DatasetError(f"{path}:{line}: unknown mesh {m!r}")
            if index[more] == index[less] or not attr:
                raise DatasetError(f"{path}:{line}: a mesh compared with itself or no attribute")
            rows.append((index[more], index[less], attr))
    if not rows:
        raise DatasetError(f"{path}: no comparisons")
    attrs = tuple(dict.fromkeys(r[2] for r in rows))
    table: dict[tuple[int, int], np.ndarray] = {}
    for more, less, attr in rows:
        key = (min(more, less), max(more, less))
        lab = table.setdefault(key, np.full(len(attrs), -1, np.int8))
        value = 1 if more == key[0] else 0
        a = attrs.index(attr)
        if lab[a] not in (-1, value):
            raise DatasetError(
                f"{path}: meshes {names[key[0]]}, {names[key[1]]} compared both ways"
            )
        lab[a] = value
    keys = sorted(table)
    i = np.array([k[0] for k in keys], np.int64)
    j = np.array([k[1] for k in keys], np.int64)
    return i, j, np.stack([table[k] for k in keys]), attrs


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
        root = Path(self.path)
        if not root.is_dir():
            raise DatasetError(f"{root}: not a folder of meshes")
        files = sorted(p for p in root.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise DatasetError(f"{root}: no .obj or .ply meshes")
        self._files.extend(files)

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return self._pairs()[3]

    def _pairs(self):
        return read_pairs_csv(Path(self.path) / self.pairs, [p.name for p in self._files])

    def template(self) -> Template:
        verts, faces = read_mesh(self._files[0])
        structure = read_structure_json(Path(self.path) / self.structure, len(verts))
        labels_path = Path(self.path) / "labels.npy"
        if labels_path.exists():
            labels = np.load(labels_path, allow_pickle=False).astype(np.int8)
            if labels.shape != (len(verts),):
                raise DatasetError(f"{labels_path}: shape {labels.shape}, expected ({len(verts)},)")
            names = tuple(f"part{k}" for k in range(int(labels.max()) + 1))
        else:
            labels, names = np.zeros(len(verts), np.int8), ("surface",)
        return Template(verts * self.scale, faces, structure, labels, names, chart_size=64)

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        if n not in (None, len(self._files)):
            raise SourceError(f"folder {self.path} holds {len(self._files)} meshes, not {n}")
        i, j, labels, names = self._pairs()
        attributes = tuple(attributes) or names
        check_attributes(attributes, names, self.name)
        labels = labels[:, [names.index(a) for a in attributes]]
        keep = (labels >= 0).any(axis=1)
        n_files = len(self._files)
        return Samples(
            params=np.arange(n_files, dtype=np.float64)[:, None],
            param_names=("file_index",),
            attributes=np.full((n_files, len(attributes)), np.nan),
            attribute_names=attributes,
            pairs=(i[keep], j[keep], labels[keep]),
            info={"files": [p.name for p in self._files]},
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
