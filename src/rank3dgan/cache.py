"""Where the project keeps what it builds once and reads afterwards.

``$RANK3DGAN_CACHE`` when set, else ``.cache/`` at the repository root. It holds the anny model
files (``anny/``, :mod:`rank3dgan.data.anny_model`) and the chart operators of each template
(``operators/``, :mod:`rank3dgan.charts.operator_cache`). Deleting it is always safe: each
part is rebuilt on first use.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """The cache folder (not created here)."""
    root = os.environ.get("RANK3DGAN_CACHE")
    if root:
        return Path(root)
    return Path(__file__).resolve().parents[2] / ".cache"
