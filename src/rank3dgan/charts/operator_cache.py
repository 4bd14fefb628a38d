"""Chart operators kept on disk, so that a template is flattened once per machine, not per run.

Flattening a template for every chart and building W and L takes seconds (anny-body's 26
charts at 64²: most of a `train` start-up or a `load_checkpoint`), while reading the result
back takes milliseconds. :func:`read` and :func:`write` keep one ``.npz`` per template in
``operators/`` of the project cache (:func:`rank3dgan.cache.cache_root`), named by
:func:`cache_key`: the template's content, the chart size, the sparse backend and the source of
the code that builds operators, so an edit of that code never reads stale operators.
"""

from __future__ import annotations

import functools
import hashlib
import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from rank3dgan.atomic import atomic_path
from rank3dgan.cache import cache_root
from rank3dgan.charts.structure import ChartStructure

FORMAT = 1
"""Bumped when the file layout changes."""
_MATRICES = ("sampling", "lift", "lift_generated")


@functools.cache
def code_digest() -> str:
    """SHA-256 of the modules whose code decides the operators (geometry/ and the chart
    modules that call it)."""
    package = Path(__file__).resolve().parents[1]
    files = sorted((package / "geometry").glob("*.py"))
    files += [package / "charts" / name for name in ("multichart.py", "structure.py")]
    digest = hashlib.sha256(f"format {FORMAT}".encode())
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_key(
    verts: np.ndarray, faces: np.ndarray, structure: ChartStructure, size: int, backend: str
) -> str:
    """The name of one template's operators.

    Args:
        verts: template vertices, shape (V, 3), float64 C-contiguous.
        faces: shape (F, 3), int64 C-contiguous.
        structure: landmarks and charts.
        size: chart size n.
        backend: the sparse backend that flattens (``"scipy"`` or ``"cholmod"``).
    """
    digest = hashlib.sha256(verts.tobytes())
    digest.update(faces.tobytes())
    digest.update(json.dumps(structure.to_json(), sort_keys=True).encode())
    digest.update(f"{int(size)} {backend} {code_digest()}".encode())
    return digest.hexdigest()


def cache_path(key: str) -> Path:
    """Where the operators named ``key`` are kept."""
    return cache_root() / "operators" / f"{key}.npz"


def write(path: Path, ops) -> bool:
    """Keep ``ops`` (a :class:`~rank3dgan.charts.multichart.ChartOperators`) at ``path``.

    Returns:
        Whether it was written: a cache that cannot be written (read-only, full disk) is
        reported on stderr and skipped, never an error.
    """
    arrays = {
        "size": np.array(ops.size),
        "solver": np.array(ops.solver),
        "density": ops.density,
        "flips": np.asarray(ops.flips, dtype=np.int64).reshape(-1, 2),
        "timings": np.array(json.dumps(ops.timings)),
    }
    for name in _MATRICES:
        matrix = getattr(ops, name).tocsr()
        arrays[f"{name}_data"] = matrix.data
        arrays[f"{name}_indices"] = matrix.indices
        arrays[f"{name}_indptr"] = matrix.indptr
        arrays[f"{name}_shape"] = np.asarray(matrix.shape, dtype=np.int64)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            np.savez(tmp, **arrays)
    except OSError as err:
        print(f"rank3dgan: chart operators not cached ({err})", file=sys.stderr)
        return False
    return True


def read(path: Path) -> dict | None:
    """The operators kept at ``path`` as the fields of a
    :class:`~rank3dgan.charts.multichart.ChartOperators` less its structure (the key holds the
    structure's content), or None where there are none or the file is unreadable (then they
    are rebuilt and the file replaced)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            matrices = {
                name: sp.csr_matrix(
                    (f[f"{name}_data"], f[f"{name}_indices"], f[f"{name}_indptr"]),
                    shape=tuple(int(s) for s in f[f"{name}_shape"]),
                )
                for name in _MATRICES
            }
            return dict(
                size=int(f["size"]),
                density=np.array(f["density"]),
                flips=tuple((int(a), int(b)) for a, b in f["flips"]),
                solver=str(f["solver"]),
                timings=json.loads(str(f["timings"])),
                **matrices,
            )
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, json.JSONDecodeError):
        return None
