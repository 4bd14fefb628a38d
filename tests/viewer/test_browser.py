"""End to end in a real headless browser (Debian's Chromium driven by Playwright): open the page,
move a slider, see the mesh change, download an OBJ, survive an unreadable upload, load a mesh.

Skipped only where /usr/bin/chromium is absent (``make test`` installs it with apt-get).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from chromium import chromium_page, needs_chromium

pytestmark = needs_chromium


def wait_for(condition, timeout: float = 60.0, what: str = "condition") -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture
def app(viewer_checkpoint):
    from rank3dgan.viewer import start_viewer

    app = start_viewer(viewer_checkpoint, port=0)
    yield app
    app.stop()


@pytest.fixture
def page(tmp_path):
    with chromium_page(
        tmp_path / "profile", accept_downloads=True, viewport={"width": 1280, "height": 900}
    ) as page:
        yield page


def test_slider_download_and_upload_in_chromium(app, page, tmp_path):
    state, mesh = app.state, app.controls["mesh"]
    page.goto(app.url)
    page.get_by_text(f"mesh #1 · {state.digest}").wait_for()

    # Move the weight slider with the keyboard: five steps of 0.01.
    slider = page.get_by_role("slider").first
    slider.focus()
    for _ in range(5):
        slider.press("ArrowRight")
    wait_for(lambda: state.r[0] == 0.05, what="weight = 0.05 on the server")
    page.get_by_text(f"· {state.digest} ·").wait_for()  # the page shows the new mesh's hash
    assert state.revision > 1 and np.array_equal(mesh.vertices, state.verts)
    page.get_by_text("--r weight=0.05", exact=False).wait_for()  # the reproducing command

    # Download the current mesh as OBJ: the browser saves exactly the server's export.
    with page.expect_download() as download:
        page.get_by_role("button", name="download OBJ").click()
    name, data = state.export("obj")
    assert download.value.suggested_filename == name == "view-seed0-weight+0.050-height+0.000.obj"
    saved = tmp_path / name
    download.value.save_as(saved)
    assert saved.read_bytes() == data

    # An unreadable upload: an error in the page, the server goes on.
    junk = tmp_path / "junk.obj"
    junk.write_text("not a mesh\n")
    revision = state.revision
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="load mesh").click()
    chooser.value.set_files(junk)
    page.get_by_text("load mesh failed").first.wait_for()
    assert state.revision == revision and state.source is None

    # Load the downloaded mesh: its encoded r goes on the sliders, then it is edited live.
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="load mesh").click()
    chooser.value.set_files(saved)
    page.get_by_text(f"encoded from {name}:").wait_for()
    assert state.source == name and state.seed is None
    wait_for(
        lambda: abs(float(slider.get_attribute("aria-valuenow")) - state.r[0]) < 0.006,
        what="the encoded weight on the slider",
    )
    revision = state.revision
    slider.press("ArrowLeft")
    wait_for(lambda: state.revision > revision, what="an edit of the uploaded mesh")
    assert state.source == name

    timings = {"updates_ms": [round(t, 2) for t in app.updates_ms]}
    Path(os.environ.get("RANK3DGAN_TIMING_LOG", tmp_path / "timing.json")).write_text(
        json.dumps(timings)
    )
    print("viewer server-side update times (ms):", timings["updates_ms"])
