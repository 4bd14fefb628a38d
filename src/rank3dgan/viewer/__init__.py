"""The browser viewer (``rank3dgan view``): attribute sliders over a trained model.

``ViewerState`` holds the server-side logic (mesh for a seed and r, uploads, exports, the plane
grid, the reproducing command) and needs no browser; ``start_viewer`` / ``serve`` put it behind
a viser page (``pip install 'rank3dgan[viewer]'``).
"""

from rank3dgan.viewer.state import ViewerError, ViewerState, load_viewer_model

__all__ = ["ViewerError", "ViewerState", "load_viewer_model", "serve", "start_viewer"]


def __getattr__(name: str):  # noqa: ANN202 - viser is imported only when the page is served
    if name in ("serve", "start_viewer"):
        from rank3dgan.viewer import app

        return getattr(app, name)
    raise AttributeError(name)
