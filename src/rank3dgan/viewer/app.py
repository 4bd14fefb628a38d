"""The browser page: a viser server whose controls drive a ``ViewerState``.

    app = start_viewer("RUN/checkpoint-last.pt", host="127.0.0.1", port=8080)
    print(app.url)   # open it in a browser
    app.stop()

viser (https://viser.studio) ships its web client in its wheel and keeps the page and the Python
objects in sync over a websocket: the sliders, buttons and the mesh below are Python handles.
Callbacks run on viser's thread pool; one lock serialises them, and each reads the control's
value when it runs, so a burst of slider events computes only the latest value.
"""

from __future__ import annotations

import functools
import os
import shlex
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rank3dgan.apps.meshio import UNITS
from rank3dgan.viewer.state import (
    MAX_SEED,
    PLANE_STEPS,
    ViewerError,
    ViewerState,
    load_viewer_model,
)

SLIDER_STEP = 0.01
"""Step of the attribute sliders; values are rounded to it so the printed command is short."""
MESH_COLOR = (170, 190, 225)


def import_viser() -> Any:
    """The viser module, or ViewerError saying how to install it."""
    try:
        import viser
    except ImportError:
        raise ViewerError(
            "the viewer needs viser: pip install 'rank3dgan[viewer]' (or pip install viser)"
        ) from None
    return viser


@dataclass
class ViewerApp:
    """A running viewer: the viser server, the state it shows and its page controls."""

    server: Any
    """The ``viser.ViserServer``."""
    state: ViewerState
    controls: dict[str, Any] = field(default_factory=dict)
    """GUI handles by name: ``seed``, ``random``, ``r:NAME``, ``upload``, ``units``, ``status``,
    ``reproduce``, ``message``, ``download:obj`` ...; ``mesh`` is the scene's mesh handle."""
    lock: threading.RLock = field(default_factory=threading.RLock)
    updates_ms: list[float] = field(default_factory=list)
    """Server-side time of every mesh update (state + sending the vertices), in ms."""

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.server.stop()


def start_viewer(
    checkpoint: str | os.PathLike,
    host: str = "127.0.0.1",
    port: int = 8080,
    device: str = "cpu",
    seed: int = 0,
    verbose: bool = False,
) -> ViewerApp:
    """Load the checkpoint (failing before anything listens) and start serving the page.

    Args:
        host: address to bind; the default serves this machine only.
        port: first port tried (viser moves on to the next free one; 0 picks any).

    Raises:
        ValueError: bad checkpoint (one clear message), bad port, viser missing.
    """
    if not 0 <= int(port) <= 65535:
        raise ViewerError(f"--port {port} is not a TCP port; give one in 1..65535 (0: any free)")
    viser = import_viser()
    state = ViewerState(load_viewer_model(checkpoint, device), seed=seed)
    server = viser.ViserServer(host=host, port=port, label="rank3dgan view", verbose=verbose)
    app = ViewerApp(server=server, state=state)
    try:
        _build_page(app)
    except BaseException:
        server.stop()
        raise
    return app


def serve(
    checkpoint: str | os.PathLike,
    host: str = "127.0.0.1",
    port: int = 8080,
    device: str = "cpu",
) -> None:
    """``rank3dgan view``: serve the page until Ctrl-C."""
    app = start_viewer(checkpoint, host, port, device)
    names = ", ".join(app.state.attribute_names) or "none"
    print(f"rank3dgan view: {app.state.loaded.path} (attributes: {names}) at {app.url}", flush=True)
    if host not in ("127.0.0.1", "localhost", "::1"):
        print(f"rank3dgan view: listening on {host}: reachable from other machines", flush=True)
    try:
        while True:
            time.sleep(3600)
    finally:
        app.stop()


# ----------------------------------------------------------------------------------------------
# The page


def _guarded(app: ViewerApp, what: str) -> Callable[[Callable[[Any], None]], Callable[[Any], None]]:
    """Run a callback under the app's lock; a failure is shown on the page, the server goes on."""

    def wrap(func: Callable[[Any], None]) -> Callable[[Any], None]:
        @functools.wraps(func)
        def run(event: Any) -> None:
            with app.lock:
                try:
                    func(event)
                    app.controls["message"].content = ""
                except Exception as exc:  # a bad request must not stop the server
                    text = str(exc) if isinstance(exc, ValueError | OSError) else repr(exc)
                    print(f"rank3dgan view: {what} failed: {text}", file=sys.stderr, flush=True)
                    app.controls["message"].content = f"**{what} failed:** {_escape(text)}"
                    client = getattr(event, "client", None)
                    if client is not None:
                        client.add_notification(
                            f"{what} failed", text, color="red", auto_close_seconds=10
                        )

        return run

    return wrap


def _escape(text: str) -> str:
    """Markdown-safe text (file names and messages may hold * _ ` [ ])."""
    for char in "\\`*_[]<>":
        text = text.replace(char, "\\" + char)
    return text


def _frame_camera(app: ViewerApp) -> None:
    template = np.asarray(app.state.model.template_verts)  # (V, 3), Z up, facing -y
    low, high = template.min(axis=0), template.max(axis=0)
    centre = (low + high) / 2
    extent = float(np.max(high - low))
    app.server.scene.set_up_direction("+z")
    app.server.initial_camera.look_at = tuple(centre)
    app.server.initial_camera.position = tuple(centre + np.array([0.35, -1.6, 0.2]) * extent)


def _build_page(app: ViewerApp) -> None:
    server, state, controls = app.server, app.state, app.controls
    gui = server.gui
    gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
    _frame_camera(app)
    controls["mesh"] = server.scene.add_mesh_simple(
        "/mesh", state.verts, state.faces.astype(np.uint32), color=MESH_COLOR, side="double"
    )
    checkpoint = _escape(state.loaded.path.name)
    gui.add_markdown(f"**rank3dgan** · `{checkpoint}` · step {state.model.step}")
    controls["message"] = gui.add_markdown("")

    controls["seed"] = gui.add_number(
        "seed (z)", initial_value=state.seed, min=0, max=MAX_SEED, step=1
    )
    controls["random"] = gui.add_button("random z", icon=import_viser().Icon.DICE)
    for name in state.attribute_names:
        controls[f"r:{name}"] = gui.add_slider(
            name, min=-1.0, max=1.0, step=SLIDER_STEP, initial_value=0.0, hint=f"r of {name}"
        )
    controls["status"] = gui.add_markdown("")
    controls["reproduce"] = gui.add_markdown("")

    with gui.add_folder("Download"):
        for fmt in ("obj", "glb"):
            controls[f"download:{fmt}"] = gui.add_button(f"download {fmt.upper()}")
        controls["download:latents"] = gui.add_button("download latents.json")
    with gui.add_folder("Edit a mesh"):
        gui.add_markdown(
            "A mesh in the model template's vertex correspondence (written by `rank3dgan"
            " generate`, or a dataset mesh): its encoded r goes on the sliders."
        )
        controls["units"] = gui.add_dropdown("units", tuple(UNITS), initial_value="m")
        controls["upload"] = gui.add_upload_button("load mesh (OBJ, PLY, OFF, GLB)")
        controls["encoded"] = gui.add_markdown("")
    if len(state.attribute_names) == 2:
        with gui.add_folder("Plane grid"):
            first, second = state.attribute_names
            gui.add_markdown(
                f"{PLANE_STEPS} x {PLANE_STEPS} meshes for the current z: columns {first}, rows"
                f" {second}, each from -1 to 1 (labels: {first}, {second})."
            )
            controls["grid"] = gui.add_button("render plane grid")
            controls["grid_image"] = gui.add_image(
                np.full((8, 8, 3), 255, np.uint8), label="plane grid", visible=False
            )

    _connect(app)
    _show(app, 0.0)


def _show(app: ViewerApp, started: float) -> None:
    """Send the state's mesh and texts to the page; record the update's server-side time."""
    state, controls = app.state, app.controls
    controls["mesh"].vertices = state.verts
    if started:
        app.updates_ms.append(1e3 * (time.perf_counter() - started))
    controls[
        "status"
    ].content = (
        f"mesh #{state.revision} · `{state.digest}` · G + lift {state.timing.generate_ms:.1f} ms"
    )
    command = state.generate_command()
    if command is None:
        latents = state.latents_command()
        text = (
            f"{_escape(state.describe())}  \nz is not from a seed: **download latents.json**, then"
            f"\n\n```\n{latents}\n```"
        )
    else:
        text = (
            f"{_escape(state.describe())}; from the command line:\n\n```\n"
            f"{_wrap_command(command)}\n```"
        )
    controls["reproduce"].content = text
    encoded = ""
    if state.source is not None and state.r_encoded is not None:
        raw = state.r_encoded
        values = ", ".join(
            f"{n} = {v:+.3f}" for n, v in zip(state.attribute_names, raw, strict=True)
        )
        clipped = " (clipped to [-1, 1] on the sliders)" if np.any(np.abs(raw) > 1) else ""
        encoded = f"encoded from {_escape(state.source)}: {values or 'no attributes'}{clipped}"
    controls["encoded"].content = encoded


def _wrap_command(command: str) -> str:
    """A long shell command over several lines (`` \\`` continuations), one option a line."""
    out: list[str] = []
    for word in shlex.split(command):
        if word.startswith("--") or not out:
            out.append(shlex.quote(word))
        else:
            out[-1] += " " + shlex.quote(word)
    return " \\\n  ".join(out)


def _sync_controls(app: ViewerApp) -> None:
    """Put the state's seed and r on the page (server-side assignments run the update callbacks
    with ``event.client`` None, which they ignore)."""
    state, controls = app.state, app.controls
    if state.seed is not None:
        controls["seed"].value = state.seed
    for name, value in zip(state.attribute_names, state.r, strict=True):
        controls[f"r:{name}"].value = float(value)


def _connect(app: ViewerApp) -> None:
    state, controls = app.state, app.controls

    @controls["seed"].on_update
    @_guarded(app, "seed")
    def _(event: Any) -> None:
        if event.client is None:
            return
        seed = controls["seed"].value
        if seed == state.seed:
            return
        started = time.perf_counter()
        state.set_seed(seed)
        _show(app, started)

    @controls["random"].on_click
    @_guarded(app, "random z")
    def _(event: Any) -> None:
        started = time.perf_counter()
        state.random_seed()
        _show(app, started)
        _sync_controls(app)

    for name in state.attribute_names:
        slider = controls[f"r:{name}"]

        @slider.on_update
        @_guarded(app, f"slider {name}")
        def _(event: Any, name: str = name, slider: Any = slider) -> None:
            if event.client is None:
                return
            value = round(float(slider.value) / SLIDER_STEP) * SLIDER_STEP
            started = time.perf_counter()
            revision = state.revision
            state.set_attribute(name, round(value, 6))
            if state.revision != revision:
                _show(app, started)

    for fmt in ("obj", "glb"):

        @controls[f"download:{fmt}"].on_click
        @_guarded(app, f"download {fmt.upper()}")
        def _(event: Any, fmt: str = fmt) -> None:
            filename, data = state.export(fmt)
            event.client.send_file_download(filename, data, save_immediately=True)

    @controls["download:latents"].on_click
    @_guarded(app, "download latents.json")
    def _(event: Any) -> None:
        filename, data = state.latents()
        event.client.send_file_download(filename, data, save_immediately=True)

    @controls["upload"].on_upload
    @_guarded(app, "load mesh")
    def _(event: Any) -> None:
        upload = controls["upload"].value
        started = time.perf_counter()
        state.load_mesh(upload.content, upload.name, controls["units"].value)
        _show(app, started)
        _sync_controls(app)

    if "grid" in controls:

        @controls["grid"].on_click
        @_guarded(app, "plane grid")
        def _(event: Any) -> None:
            controls["grid"].disabled = True
            try:
                image = state.plane_grid()
            finally:
                controls["grid"].disabled = False
            controls["grid_image"].image = image
            controls["grid_image"].visible = True
