"""The renderer moved to :mod:`rank3dgan.render` (a ground-floor utility every layer may use).

This module keeps ``rank3dgan.apps.render`` imports working.
"""

from rank3dgan.render import (
    VIEWS,
    RenderStyle,
    mesh_bounds,
    rasterize_triangles,
    render_grid,
    render_views,
    save_png,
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
