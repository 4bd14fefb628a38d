"""The dataset directory: an atomic writer and a validating loader.

Layout (docs/training.md)::

    dataset.json    provenance, counts, attribute_names, structure, chart size, file hashes
    template.ply    the shared template mesh
    verts.npy       (N, V, 3) float32 metres, memory-mapped on load
    attributes.npy  (N, A) float32 ground truth, attribute_names order (NaN where unknown)
    params.npy      (N, Q) float32 source parameters (param_names order)
    pairs.npz       i, j (P,) int64; labels (P, A) int8; split (P,) uint8 (0 train, 1 holdout);
                    flipped (P, A) bool (label noise); mesh_split (N,) uint8
    labels.npy      (V,) int8 part label per template vertex (part_names order)
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rank3dgan.data.errors import DatasetError
from rank3dgan.data.pairs import Pairs
from rank3dgan.data.source import Structure

FORMAT = "rank3dgan-dataset"
VERSION = 1
FILES = (
    "template.ply",
    "verts.npy",
    "attributes.npy",
    "params.npy",
    "pairs.npz",
    "labels.npy",
)
PAIR_KEYS = ("i", "j", "labels", "split", "flipped", "mesh_split")
_FIX = "re-run `rank3dgan prepare` into a fresh --out directory (or with --overwrite)"


def file_sha256(path: Path, chunk: int = 1 << 24) -> str:
    """Hex SHA-256 of a file, read in 16 MB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def content_hash(file_hashes: dict[str, str]) -> str:
    """One hash over every file's hash (sorted by name)."""
    return hashlib.sha256(json.dumps(file_hashes, sort_keys=True).encode()).hexdigest()


class DatasetWriter:
    """Writes a dataset into a temporary sibling directory and renames it into place.

    An interrupted write leaves no half dataset behind: use it as a context manager; the
    temporary directory is removed on error and renamed to `out_dir` by `commit`.
    """

    def __init__(self, out_dir: str | os.PathLike, overwrite: bool = False) -> None:
        self.out_dir = Path(out_dir).resolve()
        if self.out_dir.exists() and not overwrite:
            raise DatasetError(f"{self.out_dir} exists; choose another --out or pass --overwrite")
        self.out_dir.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.out_dir.parent / f".{self.out_dir.name}.tmp-{uuid.uuid4().hex[:8]}"
        self.tmp.mkdir()
        self.verts: np.ndarray | None = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.tmp.exists():
            self.verts = None
            shutil.rmtree(self.tmp, ignore_errors=True)

    def open_verts(self, n: int, n_verts: int) -> np.ndarray:
        """(N, V, 3) float32 writable memmap for the meshes."""
        self.verts = np.lib.format.open_memmap(
            self.tmp / "verts.npy", mode="w+", dtype=np.float32, shape=(n, n_verts, 3)
        )
        return self.verts

    def link_verts(self, source: Path) -> None:
        """Take the meshes of an existing dataset's verts.npy (hard-linked where the file
        system allows, else copied), for a rewrite that changes only the small files."""
        target = self.tmp / "verts.npy"
        try:
            os.link(source, target)
        except OSError:
            shutil.copyfile(source, target)
        self.verts = np.load(target, mmap_mode="r")

    def commit(
        self,
        template_verts: np.ndarray,
        faces: np.ndarray,
        attributes: np.ndarray,
        params: np.ndarray,
        pairs: Pairs,
        mesh_split: np.ndarray,
        part_labels: np.ndarray,
        meta: dict[str, Any],
    ) -> Path:
        """Write the remaining files and dataset.json, then move the directory into place.

        Args:
            template_verts: (V, 3); faces: (F, 3).
            attributes: (N, A); params: (N, Q); mesh_split: (N,); part_labels: (V,).
            meta: dataset.json content without ``files`` and ``content_hash``.

        Returns:
            The dataset directory.
        """
        import trimesh

        if self.verts is None:
            raise DatasetError("open_verts was never called")
        if self.verts.flags.writeable:
            self.verts.flush()
        self.verts = None
        t = self.tmp
        mesh = trimesh.Trimesh(np.asarray(template_verts), np.asarray(faces), process=False)
        mesh.export(t / "template.ply", file_type="ply", encoding="binary")
        np.save(t / "attributes.npy", np.asarray(attributes, dtype=np.float32))
        np.save(t / "params.npy", np.asarray(params, dtype=np.float32))
        np.save(t / "labels.npy", np.asarray(part_labels, dtype=np.int8))
        with open(t / "pairs.npz", "wb") as f:
            np.savez(
                f,
                i=pairs.i.astype(np.int64),
                j=pairs.j.astype(np.int64),
                labels=pairs.labels.astype(np.int8),
                split=pairs.split.astype(np.uint8),
                flipped=pairs.flipped.astype(bool),
                mesh_split=np.asarray(mesh_split, dtype=np.uint8),
            )
        hashes = {name: file_sha256(t / name) for name in FILES}
        meta = {**meta, "files": hashes, "content_hash": content_hash(hashes)}
        (t / "dataset.json").write_text(json.dumps(meta, indent=1, default=_json_default))
        if self.out_dir.exists():
            trash = self.out_dir.parent / f".{self.out_dir.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(self.out_dir, trash)
            os.replace(t, self.out_dir)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(t, self.out_dir)
        return self.out_dir


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(f"not JSON-able: {type(x)}")


@dataclass(frozen=True)
class Dataset:
    """A loaded, validated dataset directory."""

    path: Path
    meta: dict[str, Any]
    """The parsed dataset.json."""
    template_verts: np.ndarray
    """(V, 3) float64 template positions."""
    faces: np.ndarray
    """(F, 3) int64 template faces."""
    verts: np.ndarray
    """(N, V, 3) float32 read-only memmap, metres."""
    attributes: np.ndarray
    """(N, A) float32 ground truth, `attribute_names` order."""
    params: np.ndarray
    """(N, Q) float32 source parameters."""
    pairs: Pairs
    mesh_split: np.ndarray
    """(N,) uint8: 0 train, 1 holdout."""
    part_labels: np.ndarray
    """(V,) int8."""
    structure: Structure

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return tuple(self.meta["attribute_names"])

    @property
    def part_names(self) -> tuple[str, ...]:
        return tuple(self.meta["part_names"])

    @property
    def chart_size(self) -> int:
        return int(self.meta["chart_size"])

    def __len__(self) -> int:
        return len(self.verts)


def _fail(path: Path, what: str) -> DatasetError:
    return DatasetError(f"{path}: {what}; {_FIX}")


def _load_npy(path: Path, dtype: Any, shape: tuple[int, ...], mmap: bool = False) -> np.ndarray:
    try:
        arr = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise _fail(path, f"unreadable ({e})") from e
    if arr.dtype != np.dtype(dtype) or arr.shape != shape:
        raise _fail(path, f"expected {np.dtype(dtype)} {shape}, found {arr.dtype} {arr.shape}")
    return arr


def load_dataset(path: str | os.PathLike, verify: Literal["fast", "full"] = "fast") -> Dataset:
    """Open a dataset directory, refusing a corrupted or mismatched one.

    Args:
        path: the directory `prepare_dataset` wrote.
        verify: ``"fast"`` checks every file's shape and every small file's hash, and the
            vertices of a few meshes for NaN; ``"full"`` also hashes verts.npy and checks every
            mesh for NaN (~2 s per GB).

    Raises:
        DatasetError: naming the file at fault and the fix.
    """
    root = Path(path)
    meta_path = root / "dataset.json"
    if not root.is_dir():
        raise DatasetError(f"{root}: not a dataset directory; create it with `rank3dgan prepare`")
    if not meta_path.exists():
        raise _fail(meta_path, "missing (not a dataset directory, or an interrupted write)")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise _fail(meta_path, f"not valid JSON ({e})") from e
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise _fail(meta_path, f"not a {FORMAT} v{VERSION} file")
    for key in ("counts", "attribute_names", "structure", "files", "content_hash", "part_names"):
        if key not in meta:
            raise _fail(meta_path, f"missing key {key!r}")
    hashes = meta["files"]
    if content_hash(hashes) != meta["content_hash"]:
        raise _fail(meta_path, "content_hash does not match the file hashes it lists")
    for name in FILES:
        f = root / name
        if not f.exists():
            raise _fail(f, "missing")
        if (name != "verts.npy" or verify == "full") and file_sha256(f) != hashes.get(name):
            raise _fail(f, "contents changed since it was written (hash mismatch)")

    c = meta["counts"]
    n, v, f_count = int(c["meshes"]), int(c["vertices"]), int(c["faces"])
    n_attr, n_param, p = len(meta["attribute_names"]), len(meta["param_names"]), int(c["pairs"])
    template_verts, faces = _load_template(root / "template.ply", v, f_count)
    verts = _load_npy(root / "verts.npy", np.float32, (n, v, 3), mmap=True)
    probe = np.unique(np.r_[0, n - 1, np.linspace(0, n - 1, 8).astype(int)]) if n else []
    check = range(n) if verify == "full" else probe
    for s in check:
        if not np.isfinite(verts[s]).all():
            raise _fail(root / "verts.npy", f"mesh {s} has NaN or inf coordinates")
    attributes = _load_npy(root / "attributes.npy", np.float32, (n, n_attr))
    params = _load_npy(root / "params.npy", np.float32, (n, n_param))
    part_labels = _load_npy(root / "labels.npy", np.int8, (v,))
    if part_labels.min(initial=0) < 0 or part_labels.max(initial=0) >= len(meta["part_names"]):
        raise _fail(root / "labels.npy", "part label outside part_names")
    pairs, mesh_split = _load_pairs(root / "pairs.npz", n, p, n_attr)
    try:
        structure = Structure.from_json(meta["structure"])
    except (KeyError, TypeError, ValueError) as e:
        raise _fail(meta_path, f"bad structure ({e})") from e
    _check_structure(meta_path, structure, v)
    return Dataset(
        root, meta, template_verts, faces, verts, attributes, params, pairs, mesh_split,
        part_labels, structure,
    )  # fmt: skip


def _load_template(path: Path, n_verts: int, n_faces: int) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as e:  # trimesh raises many types on bad files
        raise _fail(path, f"unreadable mesh ({e})") from e
    if len(mesh.vertices) != n_verts or len(mesh.faces) != n_faces:
        raise _fail(
            path,
            f"has {len(mesh.vertices)} vertices / {len(mesh.faces)} faces, dataset.json says "
            f"{n_verts} / {n_faces}",
        )
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


def _load_pairs(path: Path, n: int, p: int, n_attr: int) -> tuple[Pairs, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in PAIR_KEYS if k not in z.files]
            if missing:
                raise _fail(path, f"missing arrays {missing}")
            d = {k: z[k] for k in PAIR_KEYS}
    except (OSError, ValueError) as e:
        raise _fail(path, f"unreadable ({e})") from e
    shapes = {
        "i": (p,), "j": (p,), "labels": (p, n_attr), "split": (p,), "flipped": (p, n_attr),
        "mesh_split": (n,),
    }  # fmt: skip
    for k, shape in shapes.items():
        if d[k].shape != shape:
            raise _fail(path, f"array {k!r} has shape {d[k].shape}, expected {shape}")
    if p and (min(d["i"].min(), d["j"].min()) < 0 or max(d["i"].max(), d["j"].max()) >= n):
        raise _fail(path, f"pair index outside [0, {n})")
    if not np.isin(d["labels"], (-1, 0, 1)).all():
        raise _fail(path, "labels must be -1, 0 or 1")
    if not (np.isin(d["split"], (0, 1)).all() and np.isin(d["mesh_split"], (0, 1)).all()):
        raise _fail(path, "split values must be 0 (train) or 1 (holdout)")
    pairs = Pairs(d["i"], d["j"], d["labels"], d["split"], d["flipped"])
    return pairs, d["mesh_split"]


def _check_structure(meta_path: Path, s: Structure, n_verts: int) -> None:
    if len(s.landmarks) != len(s.landmark_names):
        raise _fail(meta_path, "structure: landmarks and landmark_names differ in length")
    if any(not 0 <= x < n_verts for x in s.landmarks):
        raise _fail(meta_path, f"structure: landmark vertex id outside [0, {n_verts})")
    if not s.groups or any(not 0 <= x < len(s.landmarks) for g in s.groups for x in g):
        raise _fail(meta_path, "structure: triplet/quadruplet index outside the landmark list")
