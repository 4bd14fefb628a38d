"""Mesh files for the applications: export (OBJ, PLY, GLB via trimesh), staged output folders
and the checks that an input mesh is in the template's vertex correspondence, units and frame.

Exported vertices load back identical: ``trimesh.load(path, process=False)`` returns the same
float32 coordinates (PLY and GLB store float32; OBJ is written with 17 decimals, exact for every
coordinate above 1e-9 m). Meshes are written in the template frame, in metres, Z up, as the data
layer stores them; GLB is not rotated to glTF's Y up, so it loads back unchanged.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from rank3dgan.atomic import atomic_path
from rank3dgan.geometry.mesh import MeshError, load_mesh

MESH_FORMATS = ("obj", "ply", "glb")
"""Formats ``generate``, ``edit`` and ``transfer`` write."""
INPUT_SUFFIXES = (".obj", ".ply", ".off", ".glb")
"""Formats an input mesh may have."""
UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001}
"""Length units of input meshes, as multipliers to metres."""

RECENTRED_OFFSET_M = 0.25
"""A mesh whose centre is further than this (and 1.5 template radii) from the template's is
taken to be re-centred, not in the template frame, and refused."""


def check_format(fmt: str) -> str:
    """``fmt`` lower-cased, or ValueError naming the choices."""
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in MESH_FORMATS:
        raise ValueError(f"unknown mesh format {fmt!r}; use one of {', '.join(MESH_FORMATS)}")
    return fmt


def format_of(path: str | os.PathLike) -> str | None:
    """The export format named by a path's suffix, or None when it names none."""
    suffix = Path(path).suffix.lower().lstrip(".")
    return suffix if suffix in MESH_FORMATS else None


def mesh_bytes(verts: np.ndarray, faces: np.ndarray, fmt: str) -> bytes:
    """The file contents of a mesh.

    Args:
        verts: (V, 3) vertex positions (written as float32).
        faces: (F, 3) vertex ids.
        fmt: "obj", "ply" (binary) or "glb".
    """
    import trimesh

    fmt = check_format(fmt)
    verts = np.asarray(verts, dtype=np.float32)
    mesh = trimesh.Trimesh(vertices=verts, faces=np.asarray(faces, np.int64), process=False)
    if fmt == "obj":
        # 9 significant digits round-trip every float32 exactly, also the tiny coordinates
        # (1e-18 m on a mirror plane) that fixed decimals would round to 0.
        out = io.StringIO()
        out.write("# rank3dgan\n")
        np.savetxt(out, verts, fmt="v %.9g %.9g %.9g")
        np.savetxt(out, np.asarray(faces, np.int64) + 1, fmt="f %d %d %d")
        return out.getvalue().encode()
    if fmt == "ply":
        from trimesh.exchange.ply import export_ply

        return export_ply(mesh, encoding="binary", vertex_normal=False, include_attributes=False)
    return mesh.export(file_type="glb")


def write_mesh(
    verts: np.ndarray, faces: np.ndarray, path: str | os.PathLike, fmt: str | None = None
) -> Path:
    """Write one mesh atomically (temporary file beside ``path``, then ``os.replace``).

    Args:
        verts: (V, 3) metres.
        faces: (F, 3).
        path: destination; its folder must exist.
        fmt: format; None takes it from the suffix.

    Raises:
        ValueError: no format given and the suffix names none.
        OSError: the folder is missing or not writable.
    """
    path = Path(path)
    fmt = fmt or format_of(path)
    if fmt is None:
        raise ValueError(
            f"{path}: cannot tell the mesh format from the suffix; end the name with "
            f"{', '.join('.' + f for f in MESH_FORMATS)}"
        )
    data = mesh_bytes(verts, faces, fmt)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces of an OBJ, PLY, OFF or GLB file, in file
    order (nothing merged or reordered).

    Raises:
        MeshError: missing, unreadable or not a triangle mesh.
    """
    path = Path(path)
    if path.suffix.lower() != ".glb":
        if path.is_file() and path.suffix.lower() not in INPUT_SUFFIXES:
            raise MeshError(
                f"{path}: unsupported mesh format {path.suffix!r}; use one of "
                f"{', '.join(INPUT_SUFFIXES)}"
            )
        mesh = load_mesh(path)
        return mesh.verts, mesh.faces
    if not path.is_file():
        raise MeshError(f"{path}: no such file; give the path of an OBJ, PLY, OFF or GLB mesh")
    import trimesh

    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshError(f"{path}: could not be read as a mesh ({exc})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"{path}: holds no triangles; give a triangle mesh")
    return np.asarray(loaded.vertices, np.float64), np.asarray(loaded.faces, np.int64)


def _triangle_set(faces: np.ndarray) -> np.ndarray:
    """Faces as sorted vertex triples in sorted row order (order and orientation removed)."""
    tri = np.sort(np.asarray(faces, np.int64), axis=1)
    return tri[np.lexsort(tri.T[::-1])]


def check_correspondence(
    verts: np.ndarray,
    faces: np.ndarray,
    template_verts: np.ndarray,
    template_faces: np.ndarray,
    name: str,
    units: str = "m",
) -> np.ndarray:
    """An input mesh's vertices in metres, once it is known to be in the template's vertex
    correspondence, units and frame.

    Vertex order must match the template's (same count, same triangles over the same ids; face
    order and corner rotation may differ). The mesh must be in metres (or ``units``) and in the
    template frame (the data layer's frame: anny's rest pose, Z up), as generated and dataset
    meshes are; scale and position are checked against the template so a mesh in centimetres
    or millimetres, or far away, is refused with a message saying so.

    Args:
        verts: (V, 3) input vertices in ``units``.
        faces: (F, 3) input faces.
        template_verts: (V, 3) metres.
        template_faces: (F, 3).
        name: the file, for messages.
        units: length unit of ``verts``: m, dm, cm or mm.

    Returns:
        (V, 3) float32 metres.

    Raises:
        MeshError: another topology, another vertex order, NaN, another unit or frame.
    """
    if units not in UNITS:
        raise MeshError(f"unknown unit {units!r}; use one of {', '.join(UNITS)}")
    verts = np.asarray(verts, np.float64)
    v_t, f_t = len(template_verts), len(template_faces)
    expected = (
        f"the model's template has {v_t} vertices and {f_t} faces; give a mesh in the same vertex "
        "correspondence (a mesh written by `rank3dgan generate`, or a dataset mesh of the same "
        "source), not a remeshed or re-exported one"
    )
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) != v_t:
        raise MeshError(f"{name}: has {len(verts)} vertices; {expected}")
    if len(faces) != f_t or not np.array_equal(_triangle_set(faces), _triangle_set(template_faces)):
        raise MeshError(
            f"{name}: has {v_t} vertices but its {len(faces)} faces connect them differently "
            f"(vertices reordered or faces changed); {expected}"
        )
    if not np.isfinite(verts).all():
        raise MeshError(f"{name}: has NaN or infinite coordinates; repair the mesh")
    verts = verts * UNITS[units]
    centre_t = template_verts.mean(axis=0)
    size_t = float(np.sqrt(((template_verts - centre_t) ** 2).sum(axis=1).mean()))
    centre = verts.mean(axis=0)
    size = float(np.sqrt(((verts - centre) ** 2).sum(axis=1).mean()))
    ratio = size / size_t
    if not 1 / 3 <= ratio <= 3:
        hint = ", like the dataset meshes"
        if units == "m" and 30 <= ratio <= 300:
            hint = "; it looks like centimetres: pass --units cm (or scale it by 0.01)"
        elif units == "m" and 300 < ratio <= 3000:
            hint = "; it looks like millimetres: pass --units mm (or scale it by 0.001)"
        elif units != "m":
            hint = f" (it was read as {units}; is that its unit?)"
        raise MeshError(
            f"{name}: is {ratio:.3g} times the template's size (RMS radius {size:.3g} m against "
            f"{size_t:.3g} m); meshes must be in metres{hint}"
        )
    # Same faces, but vertices listed in another order: the triangles then join far-apart
    # points, so edges are much longer than the template's (a shape change is not).
    edges = np.concatenate([template_faces[:, [0, 1]], template_faces[:, [1, 2]],
                            template_faces[:, [2, 0]]])  # fmt: skip
    stretch = float(
        np.linalg.norm(verts[edges[:, 0]] - verts[edges[:, 1]], axis=1).mean()
        / np.linalg.norm(template_verts[edges[:, 0]] - template_verts[edges[:, 1]], axis=1).mean()
    )
    if stretch > 3:
        raise MeshError(
            f"{name}: its edges are {stretch:.3g} times longer than the template's on average: "
            f"the vertices are not in the template's order; {expected}"
        )
    offset = float(np.linalg.norm(centre - centre_t))
    # Real anny faces sit up to 1.4 template radii (7 cm) from the template's centre, the head
    # moving with body height, and generated ones a little further (8 cm seen); a re-centred
    # mesh is a metre or more away (a face at head height, a body at hip height).
    if offset > max(1.5 * size_t, RECENTRED_OFFSET_M):
        raise MeshError(
            f"{name}: its centre is {offset:.3g} m from the template's (RMS radius {size_t:.3g} "
            "m); meshes must be in the template frame (anny's rest pose, Z up, metres), as "
            "dataset and generated meshes are: move it back rather than re-centring it"
        )
    return verts.astype(np.float32)


# ----------------------------------------------------------------------------------------------
# Output folders: everything is written into a hidden staging folder beside the destination and
# renamed into place at the end, so a failure (or Ctrl-C) leaves no partial output.


@contextlib.contextmanager
def staged_dir(out: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Yield an empty staging folder; on success it becomes ``out``.

    Args:
        out: destination folder. It may not exist yet (its parent folders are created) or be
            empty; a non-empty one is replaced only with ``overwrite``.
        overwrite: replace a non-empty ``out``.

    Raises:
        FileExistsError: ``out`` holds files and ``overwrite`` is False.
        OSError: the parent is not writable, or ``out`` is a file.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise FileExistsError(f"{out}: folder is not empty; pass --overwrite or another --out")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise type(exc)(f"{out}: cannot write there ({exc.strerror or exc})") from None
    try:
        yield stage
        os.chmod(stage, 0o755)
        if out.is_dir():
            trash = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=parent))
            os.replace(out, trash / out.name)
            os.replace(stage, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def check_writable_file(path: str | os.PathLike, overwrite: bool = True) -> Path:
    """``path`` if a file can be created there (its folder exists and is writable).

    Args:
        overwrite: whether an existing file may be replaced.

    Raises:
        OSError: the folder is missing or read-only, ``path`` is a folder, or it exists and
            ``overwrite`` is False (FileExistsError).
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder; give a file name such as out.obj")
    if not overwrite and path.exists():
        raise FileExistsError(
            f"{path}: exists; pass --overwrite to replace it or choose another --out"
        )
    if not folder.is_dir():
        raise FileNotFoundError(f"{path}: folder {folder} does not exist; create it first")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=folder)
    except OSError as exc:
        raise type(exc)(f"{path}: cannot write there ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)
    return path
