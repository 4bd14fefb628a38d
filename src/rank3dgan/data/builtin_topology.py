"""Meshes with a built-in template's topology get its shipped structure and part labels.

A folder of meshes exported from anny (``anny-body-lite``, ``anny-body``, ``anny-face``) needs
no structure file: same vertex count and the very same faces array mean the same vertex ids, so
the shipped landmarks and triplets apply as they are. Counts are compared first, so a mesh of
another topology never builds an anny model (the first build takes about a minute).
"""

from __future__ import annotations

import functools

import numpy as np

from rank3dgan.data.source import Template

BUILTIN_TOPOLOGIES: dict[str, tuple[int, int]] = {
    "anny-body-lite": (1155, 2306),
    "anny-body": (12411, 24818),
    "anny-face": (1789, 3506),
}
"""Built-in template name -> (vertices, faces) of its mesh (anny 0.6.2)."""


@functools.cache
def builtin_template(name: str) -> Template:
    """The built-in template ``name`` (built once per process; callers must not modify it)."""
    from rank3dgan.data.anny_sources import AnnyBodySource, AnnyFaceSource

    if name not in BUILTIN_TOPOLOGIES:
        raise ValueError(f"no built-in template {name!r}; choose one of {list(BUILTIN_TOPOLOGIES)}")
    if name == "anny-face":
        return AnnyFaceSource().template()
    return AnnyBodySource(lite=name == "anny-body-lite").template()


def match_builtin_topology(n_verts: int, faces: np.ndarray) -> str | None:
    """The built-in template whose mesh has these vertices and exactly these faces, if any.

    Args:
        n_verts: V, the mesh's vertex count.
        faces: (F, 3) vertex ids.

    Returns:
        ``"anny-body-lite"``, ``"anny-body"``, ``"anny-face"`` or None.
    """
    faces = np.asarray(faces)
    for name, counts in BUILTIN_TOPOLOGIES.items():
        if counts != (n_verts, len(faces)):
            continue  # cheap test first: no anny build for another topology
        if np.array_equal(builtin_template(name).faces, faces):
            return name
    return None
