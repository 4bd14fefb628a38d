"""Loading the anny body model from a project cache.

anny's first model build takes about a minute and writes ~830 MB of intermediate files; the models
themselves need only their compact files (~75 MB for the two this project uses). So every model
the project uses is built in one go, then the intermediate files are deleted.

Rules from notes/anny.md: set ANNY_CACHE_DIR before importing anny; never use the topologies
``smpl``/``smplx`` (they download non-commercial data); use ``skinning_method="lbs"`` (the default
imports warp, which prints to stdout).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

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
    """The anny cache: ``$RANK3DGAN_CACHE/anny`` or ``<repo>/.cache/anny``."""
    root = os.environ.get("RANK3DGAN_CACHE")
    if root:
        return Path(root) / "anny"
    repo = Path(__file__).resolve().parents[3]
    return repo / ".cache" / "anny"


def _import_anny():
    """Import anny with its cache pointed at the project cache."""
    if "anny" not in sys.modules:
        os.environ["ANNY_CACHE_DIR"] = str(cache_dir())
    import anny
    import anny.paths

    # Also when anny was imported first by someone else.
    anny.paths.set_anny_cache_path(str(cache_dir()))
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


def ensure_cache() -> Path:
    """Build every model the project uses if the cache lacks one, then prune it.

    Returns:
        The cache directory.
    """
    root = cache_dir()
    ready = root / _READY
    if ready.exists():
        files = json.loads(ready.read_text())["files"]
        if all((root / f).exists() for f in files):
            return root
    root.mkdir(parents=True, exist_ok=True)
    for topology in MODEL_KWARGS:
        _build(topology)
    files = sorted(str(p.relative_to(root)) for p in root.glob("v*/build_compact_*.safetensors"))
    prune_cache()
    ready.write_text(json.dumps({"files": files, "models": MODEL_KWARGS}, indent=1))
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
