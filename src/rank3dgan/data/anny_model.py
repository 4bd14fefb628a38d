"""Loading the anny body model from a project cache.

anny's first model build writes ~830 MB of intermediate files; the models themselves need only
their compact files (~75 MB for the two this project uses). So every model the project uses is
built in one go, then the intermediate files are deleted.

Most of that build is anny reading its 1,136 blend-shape files, a line at a time in Python (245 s
of a 290 s build, measured with anny 0.6.2). :func:`read_blend_shape` reads the same files in a
few vectorised numpy calls and gives the same tensors, bit for bit; anny's build uses it (see
:func:`_import_anny`), so a fresh machine builds in well under a minute.

Rules for anny (measured): set ANNY_CACHE_DIR before importing anny; never use the topologies
``smpl``/``smplx`` (they download non-commercial data); use ``skinning_method="lbs"`` (the default
imports warp, which prints to stdout).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from rank3dgan.cache import cache_root

# Topologies this project uses: the full mesh (bodies, faces, arms; with the 52 face units) and
# the 1,229-vertex lite topology. Building both at once lets the intermediate files be pruned.
FULL = "anny"
LITE = "notoes_collapse10pc"
MODEL_KWARGS: dict[str, dict[str, Any]] = {
    FULL: {"topology": FULL, "facial_actions": "all"},
    LITE: {"topology": LITE},
}
FORBIDDEN_TOPOLOGIES = ("smpl", "smplx")
_READY = "rank3dgan-ready.json"


def cache_dir() -> Path:
    """The anny cache: ``anny/`` in the project cache (``$RANK3DGAN_CACHE/anny`` or
    ``<repo>/.cache/anny``)."""
    return cache_root() / "anny"


def read_blend_shape(filename, vertices_count: int, world_transformation, dtype):
    """anny's ``load_blend_shape``, vectorised: one gzipped text file of ``index dx dy dz``
    lines (decimetres) -> the (vertices_count, 3) offsets in anny's world frame.

    The same result as anny's line-by-line reader, bit for bit: each number is parsed to a
    float64 (numpy and Python's ``float`` both round correctly) and then cast to ``dtype``, and
    a repeated index keeps its last line. Files that are not four numbers a line go to anny's
    own reader, which raises what it raises.

    Args:
        filename: path of a ``.target.gz`` file.
        vertices_count: the template's vertex count.
        world_transformation: anny's transform (``.apply`` maps (V, 3) tensors).
        dtype: the torch dtype of the result.

    Returns:
        Offsets, shape (vertices_count, 3).
    """
    import gzip

    import torch
    from anny.models import full_model

    with gzip.open(filename, "rb") as archive:
        text = archive.read()
    lines = text.split(b"\n")
    rows = sum(1 for line in lines if line.strip())
    values = np.array(text.split(), dtype=np.float64)
    if values.size != 4 * rows:
        return full_model._anny_load_blend_shape(
            filename, vertices_count, world_transformation, dtype
        )
    values = values.reshape(rows, 4)
    index = values[:, 0].astype(np.int64)
    if not (np.all(values[:, 0] == index) and index.min(initial=0) >= 0) or (
        index.max(initial=-1) >= vertices_count
    ):
        return full_model._anny_load_blend_shape(
            filename, vertices_count, world_transformation, dtype
        )
    offsets = np.zeros((vertices_count, 3), dtype=np.float64)
    last = np.unique(index[::-1], return_index=True)[1]  # each index's last line
    keep = len(index) - 1 - last
    offsets[index[keep]] = values[keep, 1:]
    blend_shape = torch.from_numpy(offsets).to(dtype)
    return world_transformation.apply(blend_shape)


def _import_anny():
    """Import anny with its cache pointed at the project cache, and its blend-shape reader
    replaced by :func:`read_blend_shape` (the same tensors, ~30x faster)."""
    if "anny" not in sys.modules:
        os.environ["ANNY_CACHE_DIR"] = str(cache_dir())
    import anny
    import anny.paths
    from anny.models import full_model

    # Also when anny was imported first by someone else.
    anny.paths.set_anny_cache_path(str(cache_dir()))
    if not hasattr(full_model, "_anny_load_blend_shape"):
        full_model._anny_load_blend_shape = full_model.load_blend_shape
        full_model.load_blend_shape = read_blend_shape
    return anny


def _build(topology: str):
    import torch

    if topology in FORBIDDEN_TOPOLOGIES:
        raise ValueError(f"topology {topology!r} downloads non-commercial data; not allowed")
    anny = _import_anny()
    # Building some topologies imports warp, which prints a banner to stdout.
    with contextlib.redirect_stdout(sys.stderr):
        model = anny.Anny(skinning_method="lbs", **MODEL_KWARGS[topology])
    return model.to(dtype=torch.float32)


def prune_cache() -> list[Path]:
    """Delete anny's intermediate cache files, keeping the compact model files.

    Returns:
        The deleted paths.
    """
    removed = []
    for path in cache_dir().glob("v*/*.safetensors"):
        if path.name.startswith(("load_data_", "build_model_data_")):
            path.unlink()
            removed.append(path)
    return removed


_PROCESS_LOCK = threading.RLock()
_held = 0  # how deep this process is inside `_cache_lock`


@contextlib.contextmanager
def _cache_lock(root: Path):
    """An exclusive lock on the cache for this process (``fcntl.flock`` on ``anny.lock``
    beside it), so that processes started together build it once: the others wait, then find
    it ready. Re-entrant within a process: a second flock on a new descriptor of the same file
    would wait for this process itself. Where ``fcntl`` is missing (not POSIX) there is only
    the in-process lock."""
    global _held
    with _PROCESS_LOCK:
        if _held:
            _held += 1
            try:
                yield
            finally:
                _held -= 1
            return
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            fcntl = None
        root.parent.mkdir(parents=True, exist_ok=True)
        with open(root.parent / f"{root.name}.lock", "w") as handle:
            if fcntl is not None:
                _wait_for_flock(fcntl, handle)
            _held = 1
            try:
                yield
            finally:
                _held = 0
                if fcntl is not None:
                    fcntl.flock(handle, fcntl.LOCK_UN)


LOCK_WAIT_S = 600.0
"""How long a process waits for another's cache build (which takes well under a minute)
before it gives up with an error rather than hanging."""


def _wait_for_flock(fcntl, handle) -> None:
    deadline = time.monotonic() + LOCK_WAIT_S
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"waited {LOCK_WAIT_S:.0f} s for the anny cache lock {handle.name}: another "
                    "process is building the cache or is stuck; stop it (the lock is released "
                    "when it exits) and run again"
                ) from None
            time.sleep(0.2)


def _is_ready(root: Path) -> bool:
    ready = root / _READY
    if not ready.exists():
        return False
    try:
        files = json.loads(ready.read_text())["files"]
    except (json.JSONDecodeError, KeyError, TypeError):
        return False
    return all((root / f).exists() for f in files)


def ensure_cache() -> Path:
    """Build every model the project uses if the cache lacks one, then prune it.

    Safe across processes: the build runs under `_cache_lock`, and the file that marks the
    cache ready is written last, atomically, so a process never sees a half-built cache as
    ready nor prunes files another one is reading.

    Returns:
        The cache directory.
    """
    root = cache_dir()
    if _is_ready(root):
        return root
    with _cache_lock(root):
        if _is_ready(root):  # another process built it while this one waited
            return root
        root.mkdir(parents=True, exist_ok=True)
        print(f"rank3dgan: building the anny model cache in {root} (once)", file=sys.stderr)
        for topology in MODEL_KWARGS:
            _build(topology)
        files = sorted(
            str(p.relative_to(root)) for p in root.glob("v*/build_compact_*.safetensors")
        )
        prune_cache()
        tmp = root / f"{_READY}.tmp-{os.getpid()}"
        tmp.write_text(json.dumps({"files": files, "models": MODEL_KWARGS}, indent=1))
        os.replace(tmp, root / _READY)
    return root


@functools.cache
def load_model(topology: str = FULL):
    """The anny model of one topology, float32, lbs skinning; built once, then cached.

    Args:
        topology: ``"anny"`` (13,718 vertices, with face units) or ``"notoes_collapse10pc"``.

    Returns:
        An ``anny.Anny`` module.
    """
    if topology not in MODEL_KWARGS:
        raise ValueError(f"unknown anny topology {topology!r}; use one of {sorted(MODEL_KWARGS)}")
    ensure_cache()
    return _build(topology)


def anny_version() -> str:
    """The installed anny version."""
    from importlib.metadata import version

    return version("anny")


def rest_vertices(
    model,
    phenotypes: np.ndarray,
    facial_actions: np.ndarray | None = None,
    batch: int = 512,
) -> np.ndarray:
    """Rest-pose (A-pose) vertices of anny shapes, by the fast rest-only path.

    Bit-identical to ``model(...)["rest_vertices"]`` and ~13x faster (no skinning).

    Args:
        model: from `load_model`.
        phenotypes: (B, 6) values in [0, 1] in the order of ``model.phenotype_labels``.
        facial_actions: (B, 52) face-unit weights in [0, 1], or None for a neutral face.
        batch: meshes per torch call.

    Returns:
        (B, Vs, 3) float32, metres, Z up, facing −Y, subject's left at +X.
    """
    import torch

    n_face = len(model.facial_action_labels)
    out = np.empty((len(phenotypes), model.template_vertices.shape[0], 3), dtype=np.float32)
    with torch.no_grad():
        for s in range(0, len(phenotypes), batch):
            p = torch.as_tensor(phenotypes[s : s + batch], dtype=torch.float32)
            if facial_actions is None or n_face == 0:
                f = torch.zeros((len(p), n_face))
            else:
                f = torch.as_tensor(facial_actions[s : s + batch], dtype=torch.float32)
            c = model._get_phenotype_blendshape_coefficients(p, torch.zeros((len(p), 0)), f)
            out[s : s + len(p)] = model.get_rest_vertices(c).numpy()
    return out
