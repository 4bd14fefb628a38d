"""The source registry: the names ``rank3dgan prepare --source NAME`` accepts, and their factories.

The table is written out here instead of filled in by the sources registering themselves, so the
source modules import nothing back from it (no import loop) and the whole list reads in one place.
A new source adds its line to `SOURCES`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rank3dgan.data.anny_sources import AnnyArmsSource, AnnyBodySource, AnnyFaceSource
from rank3dgan.data.errors import SourceError
from rank3dgan.data.folder_source import FolderSource
from rank3dgan.data.pca_sources import LinearModelSource
from rank3dgan.data.source import MeshSource


def _linear_model(fmt: str) -> Callable[..., MeshSource]:
    return lambda path, **options: LinearModelSource(path=path, format=fmt, **options)


SOURCES: dict[str, Callable[..., MeshSource]] = {
    "anny-body": lambda spread="ends": AnnyBodySource(lite=False, spread=spread),
    "anny-body-lite": lambda spread="ends": AnnyBodySource(lite=True, spread=spread),
    "anny-face": lambda spread="ends": AnnyFaceSource(spread=spread),
    "anny-arms": AnnyArmsSource,
    "folder": FolderSource,
    "pca-npz": _linear_model("pca-npz"),
    "bfm2009": _linear_model("bfm2009"),
    "bfm2017": _linear_model("bfm2017"),
}


def source_names() -> tuple[str, ...]:
    """Names accepted by `get_source`."""
    return tuple(SOURCES)


def get_source(name: str, **options: Any) -> MeshSource:
    """Instantiate a registered source.

    Args:
        name: e.g. ``"anny-body-lite"``, ``"folder"``, ``"pca-npz"``.
        **options: source options (e.g. ``path=`` for user sources).

    Raises:
        SourceError: unknown name or bad options.
    """
    if name not in SOURCES:
        raise SourceError(f"unknown source {name!r}; choose one of {', '.join(SOURCES)}")
    try:
        return SOURCES[name](**options)
    except TypeError as e:
        raise SourceError(f"bad options for source {name!r}: {e}") from e
