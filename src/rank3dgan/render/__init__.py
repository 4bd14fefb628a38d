"""Headless PNG pictures of meshes: a numpy z-buffer rasteriser with Lambert shading.

Needs no display, OpenGL or GPU, so ``generate``, ``edit``, ``inspect`` and training samples can
draw pictures anywhere. The camera is orthographic; each mesh is shown in several views (front and
side by default) placed side by side on a white background. Anny bodies are Z up, facing -Y, in
metres, so the defaults are ``up_axis="z"`` and ``front_axis="-y"`` (the front view looks along +Y).

Three modules: ``raster`` draws one mesh in its views (``render_views``, ``rasterize_triangles``,
``view_basis``, ``project_points``); ``grid`` lays many meshes out in one labelled picture
(``render_grid``) and writes PNGs (``save_png``); ``markers`` draws a mesh with named vertices
marked (``render_marked``). Import every name from here, ``rank3dgan.render``.
"""

from __future__ import annotations

from rank3dgan.render.grid import render_grid, save_png
from rank3dgan.render.markers import render_marked
from rank3dgan.render.raster import (
    VIEWS,
    RenderStyle,
    mesh_bounds,
    project_points,
    rasterize_triangles,
    render_views,
    view_basis,
)

__all__ = [
    "VIEWS",
    "RenderStyle",
    "mesh_bounds",
    "project_points",
    "rasterize_triangles",
    "render_grid",
    "render_marked",
    "render_views",
    "save_png",
    "view_basis",
]
