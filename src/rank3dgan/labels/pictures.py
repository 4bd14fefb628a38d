"""Pictures of a dataset's meshes for the labelling page: one camera and one scale for all.

    pictures = MeshPictures(ds.verts, ds.faces)
    png = pictures.png(12, azimuth=30)   # mesh 12, the camera turned 30 degrees about the up axis

Two meshes shown side by side must compare in size, so every picture is framed by the same box:
a cylinder about the up axis that holds every vertex of the dataset. A mesh turned to any
azimuth stays inside it, so nothing is clipped and the scale never changes while turning. The
pictures come from the project's rasteriser (`rank3dgan.render.render_views`, front view of the
turned mesh), cropped to the cylinder's width, and are kept in an LRU cache.
"""

from __future__ import annotations

import io
import math
import threading
from collections import OrderedDict
from dataclasses import replace
from typing import Any

import numpy as np

from rank3dgan.render import RenderStyle, render_views

DEFAULT_SIZE = 384
"""Height of a picture in pixels (the width follows from the dataset's cylinder)."""
CHUNK_FLOATS = 1 << 24
"""Coordinates read at once when scanning the dataset for its bounds (memmaps stay cheap)."""


def _axis_index(axis: str) -> int:
    letter = axis.strip().lower().lstrip("+-")
    if letter not in ("x", "y", "z"):
        raise ValueError(f"up_axis must be x, y or z (optionally signed), got {axis!r}")
    return "xyz".index(letter)


def _chunks(verts: np.ndarray):
    """(n, V, 3) float64 runs of meshes, a few million coordinates at a time."""
    step = max(1, CHUNK_FLOATS // max(1, verts.shape[1] * 3))
    for start in range(0, len(verts), step):
        yield np.asarray(verts[start : start + step], dtype=np.float64)


def turntable_bounds(verts: Any, up_axis: str = "z") -> tuple[np.ndarray, np.ndarray]:
    """The box that holds every mesh at every azimuth: a cylinder about the up axis.

    Args:
        verts: (N, V, 3) vertex positions of all meshes (an array or a read-only memmap).
        up_axis: the world axis drawn upwards (``"z"`` for anny bodies).

    Returns:
        bounds: (2, 3) min and max xyz of the square prism around the cylinder, for
            ``render_views(bounds=...)``.
        centre: (3,) a point on the turning axis (the middle of the box).
    """
    if not hasattr(verts, "shape") or len(verts.shape) != 3 or verts.shape[2] != 3:
        shape = getattr(verts, "shape", type(verts).__name__)
        raise ValueError(f"verts must have shape (N, V, 3), got {shape}")
    if verts.shape[0] == 0 or verts.shape[1] == 0:
        raise ValueError(f"verts has no vertices (shape {verts.shape})")
    up = _axis_index(up_axis)
    low = np.full(3, np.inf)
    high = np.full(3, -np.inf)
    for chunk in _chunks(verts):
        if not np.isfinite(chunk).all():
            raise ValueError("verts contains NaN or infinite coordinates")
        low = np.minimum(low, chunk.min(axis=(0, 1)))
        high = np.maximum(high, chunk.max(axis=(0, 1)))
    centre = 0.5 * (low + high)
    across = [a for a in range(3) if a != up]  # the two horizontal axes
    radius = 0.0
    for chunk in _chunks(verts):
        offset = chunk[..., across] - centre[across]  # (n, V, 2)
        radius = max(radius, float(np.sqrt((offset**2).sum(axis=-1)).max()))
    bounds = np.stack([centre, centre])
    bounds[0, across] -= radius
    bounds[1, across] += radius
    bounds[:, up] = low[up], high[up]
    return bounds, centre


def turn_about_up(
    verts: np.ndarray, azimuth: float, up_axis: str, centre: np.ndarray
) -> np.ndarray:
    """The mesh as a camera turned ``azimuth`` degrees about the up axis sees it.

    The camera moves counter-clockwise seen from above (right-handed about the up direction),
    so for anny bodies (Z up, facing -Y) azimuth 90 shows the body's left side, the ``left``
    view of `rank3dgan.render.view_basis`. The mesh turns the other way about the vertical line
    through ``centre``.

    Args:
        verts: (V, 3) vertex positions.
        azimuth: degrees.
        up_axis: the world up axis, e.g. ``"z"`` or ``"-y"``.
        centre: (3,) a point on the turning axis.

    Returns:
        (V, 3) float64 turned positions.
    """
    up = np.zeros(3)
    up[_axis_index(up_axis)] = -1.0 if up_axis.strip().startswith("-") else 1.0
    angle = -math.radians(azimuth)
    cross = np.array([[0, -up[2], up[1]], [up[2], 0, -up[0]], [-up[1], up[0], 0]])
    rotation = (  # Rodrigues' formula
        math.cos(angle) * np.eye(3)
        + math.sin(angle) * cross
        + (1 - math.cos(angle)) * np.outer(up, up)
    )
    return (np.asarray(verts, np.float64) - centre) @ rotation.T + centre


class MeshPictures:
    """PNG pictures of a set of meshes at any azimuth, one camera and one scale for all.

    Args:
        verts: (N, V, 3) vertex positions (e.g. a dataset's read-only memmap), metres.
        faces: (F, 3) vertex indices shared by all meshes.
        size: picture height H in pixels; the width W is the cylinder's width at that scale.
        up_axis: the world axis drawn upwards (``"z"`` for anny bodies, ``"y"`` for many faces).
        front_axis: the direction the meshes face (azimuth 0 looks at it); ``None`` picks
            ``render_views``' default (``"-y"`` for Z up, ``"+z"`` for Y up).
        style: colour, light and anti-aliasing (`rank3dgan.render.RenderStyle`; None: its
            defaults).
        cache_size: pictures kept (LRU); each is a PNG of a few tens of kB.
        azimuth_step: azimuths are rounded to a multiple of this many degrees, so that a drag
            asks for few distinct pictures.
    """

    def __init__(
        self,
        verts: Any,
        faces: Any,
        size: int = DEFAULT_SIZE,
        up_axis: str = "z",
        front_axis: str | None = None,
        style: RenderStyle | None = None,
        cache_size: int = 512,
        azimuth_step: float = 1.0,
    ) -> None:
        if int(size) < 8:
            raise ValueError(f"size must be at least 8 pixels, got {size}")
        if azimuth_step <= 0:
            raise ValueError(f"azimuth_step must be positive, got {azimuth_step}")
        self.verts = verts
        self.faces = np.asarray(faces)
        self.size = int(size)
        self.up_axis = up_axis
        self.front_axis = front_axis
        self.style = style = RenderStyle() if style is None else style
        self.cache_size = int(cache_size)
        self.azimuth_step = float(azimuth_step)
        self.bounds, self.centre = turntable_bounds(verts, up_axis)
        # render_views frames the larger of the box's half width and half height with the margin
        # around it (raster._projected_frame); the picture keeps the columns of the cylinder.
        extent = self.bounds[1] - self.bounds[0]
        width_share = extent[(_axis_index(up_axis) + 1) % 3] / max(float(extent.max()), 1e-12)
        margin = style.margin
        width = self.size * min(1.0, width_share * (1.0 - 2.0 * margin) + 2.0 * margin)
        self.width = min(self.size, int(math.ceil(width)) + 2)
        self._cache: OrderedDict[tuple[int, float], bytes] = OrderedDict()
        self._lock = threading.Lock()

    @classmethod
    def for_dataset(cls, dataset: Any, **options: Any) -> MeshPictures:
        """Pictures of a `rank3dgan.data.Dataset`'s meshes; anny data is Z up, other data is up
        along the template's longest extent."""
        if "up_axis" not in options:
            if str(dataset.meta.get("source", "")).startswith("anny"):
                options["up_axis"] = "z"
            else:
                extent = np.ptp(np.asarray(dataset.template_verts), axis=0)
                options["up_axis"] = "xyz"[int(np.argmax(extent))]
        return cls(dataset.verts, dataset.faces, **options)

    def __len__(self) -> int:
        return len(self.verts)

    def azimuth(self, degrees: float) -> float:
        """``degrees`` rounded to the step, in [0, 360)."""
        if not math.isfinite(degrees):
            raise ValueError(f"azimuth must be a finite number of degrees, got {degrees}")
        turned = round(degrees / self.azimuth_step) * self.azimuth_step % 360.0
        return 0.0 if turned >= 360.0 - 1e-9 else round(turned, 6)

    def _index(self, k: int) -> int:
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise ValueError(f"mesh index must be an integer, got {k!r}")
        if not 0 <= k < len(self):
            raise IndexError(f"mesh {k} is not in the dataset (indices 0..{len(self) - 1})")
        return int(k)

    def image(self, k: int, azimuth: float = 0.0) -> np.ndarray:
        """Mesh ``k`` from the camera turned ``azimuth`` degrees.

        Returns:
            (H, W, 3) uint8 RGB on white, H = ``size``, W = ``width``.
        """
        k = self._index(k)
        turned = turn_about_up(self.verts[k], self.azimuth(azimuth), self.up_axis, self.centre)
        factor = int(self.style.antialias)
        # Supersample here rather than in render_views: cropping first and box-filtering uint8
        # sums takes ~25 ms less per picture than its float64 mean over the whole square.
        big = render_views(
            turned,
            self.faces,
            views=("front",),
            size=self.size * factor,
            up_axis=self.up_axis,
            front_axis=self.front_axis,
            bounds=self.bounds,
            style=replace(self.style, antialias=1),
        )  # (H * factor, H * factor, 3)
        start = (self.size - self.width) // 2 * factor
        big = big[:, start : start + self.width * factor]
        if factor == 1:
            return np.ascontiguousarray(big)
        total = np.zeros((self.size, self.width, 3), np.uint32)
        for row in range(factor):
            for col in range(factor):
                total += big[row::factor, col::factor]
        return ((total + factor * factor // 2) // (factor * factor)).astype(np.uint8)

    def cached(self, k: int, azimuth: float = 0.0) -> bool:
        """Whether `png` of mesh ``k`` at ``azimuth`` would come from the cache."""
        with self._lock:
            return (self._index(k), self.azimuth(azimuth)) in self._cache

    def png(self, k: int, azimuth: float = 0.0) -> bytes:
        """PNG bytes of `image`, from the cache when it was drawn before."""
        key = (self._index(k), self.azimuth(azimuth))
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        from PIL import Image

        buffer = io.BytesIO()
        # Level 1: a third of the default's encoding time for a few percent more bytes.
        Image.fromarray(self.image(*key)).save(buffer, format="PNG", compress_level=1)
        data = buffer.getvalue()
        with self._lock:
            self._cache[key] = data
            self._cache.move_to_end(key)
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return data
