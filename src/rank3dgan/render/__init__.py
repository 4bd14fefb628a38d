"""Headless PNG pictures of meshes: a numpy z-buffer rasteriser with Lambert shading.

Needs no display, OpenGL or GPU, so ``generate``, ``edit``, ``inspect`` and training samples can
draw pictures anywhere. The camera is orthographic; each mesh is shown in several views (front and
side by default) placed side by side on a white background. Anny bodies are Z up, facing -Y, in
metres, so the defaults are ``up_axis="z"`` and ``front_axis="-y"`` (the front view looks along +Y).

Two modules: ``raster`` draws one mesh in its views (``render_views``, ``rasterize_triangles``,
``view_basis``); ``grid`` lays many meshes out in one labelled picture (``render_grid``) and writes
PNGs (``save_png``). Import every name from here, ``rank3dgan.render``.
"""

from __future__ import annotations

from rank3dgan.render.grid import render_grid, save_png
from rank3dgan.render.raster import (
    VIEWS,
    RenderStyle,
    mesh_bounds,
    rasterize_triangles,
    render_views,
    view_basis,
)

__all__ = [
    "VIEWS",
    "RenderStyle",
    "mesh_bounds",
    "rasterize_triangles",
    "render_grid",
    "render_views",
    "save_png",
    "view_basis",
]
