"""The labelling page's pictures and server: one camera and one scale for every mesh, 4xx JSON
for bad requests (the server goes on), one pending pair per labeller, and a ``rank3dgan label``
killed with SIGKILL loses no answer and resumes from its file."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from types import SimpleNamespace

import numpy as np
import pytest

from rank3dgan.labels import LabelSession, read_answers
from rank3dgan.labels.pictures import MeshPictures, turntable_bounds
from rank3dgan.labels.server import render_page, start_label_server
from rank3dgan.render import RenderStyle, render_views

ATTRIBUTE = "weight"


@pytest.fixture(scope="module")
def label_dataset(label_data):
    from rank3dgan.data import load_dataset

    return load_dataset(label_data)


@pytest.fixture(scope="module")
def small_pictures(label_dataset):
    """Pictures 64 pixels high without supersampling: exact comparisons stay cheap."""
    return MeshPictures.for_dataset(label_dataset, size=64, style=RenderStyle(antialias=1))


@pytest.fixture(scope="module")
def server(label_dataset, tmp_path_factory):
    session = LabelSession(
        label_dataset.path, ATTRIBUTE, tmp_path_factory.mktemp("answers") / "answers.csv"
    )
    server = start_label_server(session, pictures=MeshPictures.for_dataset(label_dataset, size=96))
    yield server
    server.stop()
    session.close()


def request(url: str, path: str, body: bytes | dict | None = None, method: str | None = None):
    """(status, content type, body) of one request; a dict body is sent as JSON."""
    if isinstance(body, dict):
        body = json.dumps(body).encode()
    req = urllib.request.Request(url.rstrip("/") + path, data=body, method=method)
    if body is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=30) as response:
            return response.status, response.headers["Content-Type"], response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.headers["Content-Type"], error.read()


def api(url: str, path: str, body: dict | None = None) -> dict:
    status, kind, data = request(url, path, body)
    assert status == 200 and kind == "application/json", (status, data)
    return json.loads(data)


# ----------------------------------------------------------------------------------------------
# Pictures


def crop(square: np.ndarray, width: int) -> np.ndarray:
    start = (square.shape[0] - width) // 2
    return square[:, start : start + width]


@pytest.mark.parametrize(
    "azimuth, view", [(0, "front"), (90, "left"), (180, "back"), (270, "right")]
)
def test_azimuths_are_the_named_views_of_one_camera(label_dataset, small_pictures, azimuth, view):
    """Turning by 90 degrees steps is rendering the named view with the dataset's bounds: the same
    pixels as `render_views`, for a mesh turned about the up axis (a camera moving
    counter-clockwise seen from above, so 90 shows the body's left side)."""
    p = small_pictures
    for k in (0, 17):
        reference = render_views(
            label_dataset.verts[k], label_dataset.faces, views=(view,), size=64, bounds=p.bounds,
            style=p.style,
        )  # fmt: skip
        np.testing.assert_array_equal(p.image(k, azimuth), crop(reference, p.width))
        np.testing.assert_array_equal(p.image(k, azimuth + 360), p.image(k, azimuth))


def test_supersampled_pictures_are_render_views_within_one_level(label_dataset):
    """The pictures box-filter the supersampled render themselves (faster than render_views):
    the same picture, up to the rounding of each sample (one level of 255)."""
    p = MeshPictures.for_dataset(label_dataset, size=48)
    assert p.style.antialias == 2
    reference = render_views(
        label_dataset.verts[5], label_dataset.faces, views=("left",), size=48, bounds=p.bounds
    )
    difference = np.abs(p.image(5, 90).astype(int) - crop(reference, p.width))
    assert difference.max() <= 1


def test_no_mesh_is_clipped_at_any_azimuth_and_one_scale_holds(label_dataset, small_pictures):
    """Every mesh at every azimuth keeps a white border (nothing clipped by the crop or the frame),
    and its height in pixels is its height in metres times one scale for all meshes."""
    p, verts = small_pictures, np.asarray(label_dataset.verts)
    heights_px, heights_m = [], []
    for k in range(len(verts)):
        for azimuth in range(0, 360, 30):
            image = p.image(k, azimuth)
            assert image.shape == (64, p.width, 3)
            border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
            assert (border == 255).all(), f"mesh {k} touches the edge at azimuth {azimuth}"
        rows = np.flatnonzero((p.image(k, 0) < 255).any(axis=(1, 2)))
        heights_px.append(rows[-1] - rows[0] + 1)
        heights_m.append(np.ptp(verts[k, :, 2]))
    scale = np.array(heights_px) / np.array(heights_m)  # pixels per metre
    assert np.ptp(heights_m) > 0.3  # children and adults: the check has sizes to tell apart
    assert np.abs(np.array(heights_px) - scale.mean() * np.array(heights_m)).max() <= 1.5


def test_the_turntable_box_holds_every_vertex_at_every_azimuth():
    """A slow reference: the horizontal radius of the farthest vertex from the box's axis."""
    rng = np.random.default_rng(0)
    verts = rng.normal(size=(7, 50, 3)) + [0.3, -0.2, 1.0]
    bounds, centre = turntable_bounds(verts, "z")
    radius = max(np.hypot(*(v[:2] - centre[:2])) for mesh in verts for v in mesh)
    np.testing.assert_allclose(bounds[1, :2] - centre[:2], radius)
    np.testing.assert_allclose(centre[:2] - bounds[0, :2], radius)
    np.testing.assert_allclose(bounds[:, 2], [verts[..., 2].min(), verts[..., 2].max()])


def test_pictures_are_cached_lru_and_check_their_inputs(label_dataset):
    p = MeshPictures.for_dataset(label_dataset, size=32, cache_size=2)
    first = p.png(3, 10)
    assert first.startswith(b"\x89PNG") and p.png(3, 10.2) is first  # azimuth rounded to 1 degree
    p.png(4, 0)
    p.png(5, 0)  # evicts (3, 10), the least recently used
    assert p.png(3, 10) is not first and p.png(3, 10) == first
    with pytest.raises(IndexError, match="mesh 40 is not in the dataset"):
        p.png(40)
    with pytest.raises(ValueError, match="finite"):
        p.png(0, float("nan"))
    with pytest.raises(ValueError, match=r"shape \(N, V, 3\)"):
        MeshPictures(np.zeros((4, 3)), label_dataset.faces)


def test_a_default_picture_renders_fast(label_dataset):
    """Printed, not asserted (a loaded CI machine is slower): aim under 150 ms."""
    p = MeshPictures.for_dataset(label_dataset)
    p.png(0, 0)  # imports and first allocations
    start = time.perf_counter()
    for k in range(1, 6):
        p.png(k, 25)
    milliseconds = (time.perf_counter() - start) / 5 * 1000
    print(f"label picture {p.size}x{p.width}: {milliseconds:.0f} ms per PNG")


# ----------------------------------------------------------------------------------------------
# The server


def test_the_page_is_self_contained_and_escapes_the_question(small_pictures, label_dataset):
    session = SimpleNamespace(
        question="Which is more </script><b>athletic</b>?", attribute="athletic",
        dataset=label_dataset,
    )  # fmt: skip
    page = render_page(session, small_pictures).decode()
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", page), "an external URL"
    assert "@import" not in page and "__CONFIG__" not in page
    config = json.loads(re.search(r"const CONFIG = (\{.*?\});", page).group(1))
    assert config["question"] == session.question and config["meshes"] == 40
    assert config["width"] == small_pictures.width and config["height"] == 64
    assert "</script><b>" not in page


BAD = [
    ("GET", "/nowhere", None, 404, "no such page"),
    ("GET", "/api/next", None, 400, "labeller is missing"),
    ("GET", "/api/next?labeller=no%20spaces", None, 400, "must be 1-64 letters"),
    ("POST", "/api/answer", b"{not json", 400, "not JSON"),
    ("POST", "/api/answer", b"[1, 2]", 400, "must be a JSON object"),
    ("POST", "/api/answer", {"labeller": "a1"}, 400, "pair is missing"),
    ("POST", "/api/answer", {"labeller": "a1", "pair": 3, "answer": "left"}, 400, "string"),
    ("POST", "/api/answer", {"labeller": "a1", "pair": "x", "answer": "left"}, 400, "not the"),
    ("POST", "/api/answer", {"labeller": "a1", "pair": "x", "answer": "maybe"}, 400, "maybe"),
    ("POST", "/api/undo", {"labeller": "nobody"}, 400, "nothing to undo"),
    ("POST", "/api/undo", b"x" * 20000, 413, "over"),
    ("GET", "/api/answer", None, 405, "takes POST"),
    ("POST", "/api/progress", {}, 405, "takes GET"),
    ("PUT", "/api/undo", {}, 405, "takes POST"),
    ("GET", "/mesh/40.png", None, 404, "mesh 40 is not in the dataset (indices 0..39)"),
    ("GET", "/mesh/-1.png", None, 404, "pictures are /mesh/K.png"),
    ("GET", "/mesh/3.jpg", None, 404, "pictures are /mesh/K.png"),
    ("GET", "/mesh/3.png?az=north", None, 400, "az must be a number"),
    ("GET", "/mesh/3.png?az=inf", None, 400, "az must be a number"),
]


@pytest.mark.parametrize("method, path, body, status, message", BAD)
def test_a_bad_request_gets_4xx_json_and_the_server_goes_on(server, method, path, body, status,
                                                            message):  # fmt: skip
    got, kind, data = request(server.url, path, body, method)
    assert (got, kind) == (status, "application/json")
    assert message in json.loads(data)["error"]
    assert api(server.url, "/api/progress")["answers"] >= 0


def test_malformed_http_and_a_failing_session_get_json_too(server, monkeypatch, capsys):
    def raw_request(data: bytes) -> str:
        with socket.create_connection((server.host, server.port), timeout=10) as raw:
            raw.sendall(data)
            return raw.makefile("rb").read().decode()

    # A request line the stdlib cannot read: it answers as HTTP/0.9 (no headers), with JSON.
    assert json.loads(raw_request(b"NONSENSE\r\n\r\n"))["error"].startswith("Bad request")
    reply = raw_request(b"BREW /pot HTTP/1.1\r\nHost: x\r\n\r\n")
    assert reply.startswith("HTTP/1.1 501") and '{"error": "Unsupported method' in reply
    with socket.create_connection((server.host, server.port), timeout=10) as raw:
        raw.sendall(b"POST /api/undo HTTP/1.1\r\nHost: x\r\n\r\n")  # no Content-Length
        assert raw.makefile("rb").readline().startswith(b"HTTP/1.1 411")

    def broken():
        raise RuntimeError("planted failure")

    monkeypatch.setattr(server.session, "progress", broken)
    status, kind, data = request(server.url, "/api/progress")
    assert (status, kind) == (500, "application/json")
    assert "planted failure" in json.loads(data)["error"] and b"Traceback" not in data
    assert "Traceback" in capsys.readouterr().err  # the trace goes to the server's log
    monkeypatch.undo()
    assert api(server.url, "/api/progress")["answers"] >= 0


def test_binds_this_computer_only_and_names_a_taken_port(server):
    assert server.host == "127.0.0.1" and server.url == f"http://127.0.0.1:{server.port}/"
    with pytest.raises(OSError, match=f"cannot serve on 127.0.0.1:{server.port} .*another --port"):
        start_label_server(server.session, port=server.port, pictures=server.pictures)


def test_the_page_and_a_picture_are_served(server):
    status, kind, page = request(server.url, "/")
    assert (status, kind) == (200, "text/html; charset=utf-8")
    assert server.session.question.encode() in page
    status, kind, png = request(server.url, "/mesh/7.png?az=-30")
    assert (status, kind) == (200, "image/png")
    assert png == server.pictures.png(7, 330)


def test_two_labellers_get_separate_pending_pairs(server):
    url = server.url
    one, two = (api(url, "/api/labeller")["labeller"] for _ in range(2))
    assert one != two
    first, second = api(url, f"/api/next?labeller={one}"), api(url, f"/api/next?labeller={two}")
    assert first["pair"] != second["pair"]
    again = api(url, f"/api/next?labeller={one}")  # a reload of the page
    assert (again["pair"], again["left"], again["right"]) == (
        first["pair"],
        first["left"],
        first["right"],
    )
    # One labeller cannot answer the other's question ...
    status, _, data = request(url, "/api/answer", dict(labeller=one, pair=second["pair"],
                                                       answer="left"))  # fmt: skip
    assert status == 400 and "not the question shown" in json.loads(data)["error"]
    # ... and answering one's own leaves the other's pending.
    given = api(url, "/api/answer", dict(labeller=one, pair=first["pair"], answer="right"))
    assert given["pair"] not in (first["pair"], second["pair"])
    assert api(url, f"/api/next?labeller={two}")["pair"] == second["pair"]
    answers = read_answers(server.session.file.path)
    assert answers.labeller[-1] == one and answers.answer[-1] == "right"
    assert (answers.left[-1], answers.right[-1]) == (first["left"], first["right"])
    # Undo gives the labeller their pair back; a second undo has nothing left.
    back = api(url, "/api/undo", {"labeller": one})
    assert (back["left"], back["right"]) == (first["left"], first["right"])
    assert len(read_answers(server.session.file.path)) == len(answers) - 1
    assert request(url, "/api/undo", {"labeller": one})[0] == 400


def test_labellers_answering_at_once_lose_nothing(server):
    url, before = server.url, len(read_answers(server.session.file.path))
    failures: list[str] = []

    def label(name: str) -> None:
        try:
            shown = api(url, f"/api/next?labeller={name}")
            for answer in ("left", "right", "same", "unsure", "left"):
                shown = api(url, "/api/answer", dict(labeller=name, pair=shown["pair"],
                                                     answer=answer))  # fmt: skip
        except AssertionError as error:  # pragma: no cover (reported below)
            failures.append(str(error))

    threads = [threading.Thread(target=label, args=(f"crowd{i}",)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    assert not failures
    answers = read_answers(server.session.file.path)
    assert len(answers) == before + 20
    for i in range(4):
        mine = [a for who, a in zip(answers.labeller, answers.answer) if who == f"crowd{i}"]
        assert mine == ["left", "right", "same", "unsure", "left"]


# ----------------------------------------------------------------------------------------------
# `rank3dgan label`, killed


class LabelProcess:
    """``python -m rank3dgan label ...`` with its stdout read on a thread."""

    def __init__(self, data, out):
        command = [sys.executable, "-m", "rank3dgan", "label", "--data", str(data),
                   "--attribute", ATTRIBUTE, "--out", str(out), "--port", "0"]  # fmt: skip
        self.proc = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        end = time.monotonic() + 120
        while True:
            try:
                line = self.lines.get(timeout=max(0.1, end - time.monotonic()))
            except queue.Empty:
                self.proc.kill()
                raise AssertionError(f"no URL printed; stderr: {self.proc.stderr.read()}") from None
            match = re.fullmatch(r"label: serving (http://127\.0\.0\.1:\d+/)", line.strip())
            if match:
                self.url = match.group(1)
                return

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def kill(self) -> None:
        os.kill(self.proc.pid, signal.SIGKILL)
        assert self.proc.wait(30) == -signal.SIGKILL


def test_a_killed_label_server_loses_no_answer_and_resumes(label_dataset, tmp_path):
    out = tmp_path / "answers.csv"
    label = LabelProcess(label_dataset.path, out)
    given = []  # (labeller, left, right, answer) the server acknowledged, in order
    try:
        who = api(label.url, "/api/labeller")["labeller"]
        shown = api(label.url, f"/api/next?labeller={who}")
        for answer in ("left", "same", "right", "unsure", "left"):
            given.append((who, shown["left"], shown["right"], answer))
            shown = api(label.url, "/api/answer", dict(labeller=who, pair=shown["pair"],
                                                       answer=answer))  # fmt: skip
        shown = api(label.url, "/api/undo", {"labeller": who})
        assert (shown["left"], shown["right"]) == given.pop()[1:3]
        given.append((who, shown["left"], shown["right"], "right"))
        api(label.url, "/api/answer", dict(labeller=who, pair=shown["pair"], answer="right"))
    finally:
        label.kill()  # mid-session: a pair is pending, nothing was closed

    def live():
        a = read_answers(out, len(label_dataset))
        return list(zip(a.labeller, a.left.tolist(), a.right.tolist(), a.answer))

    assert live() == given and read_answers(out).undone == 1

    again = LabelProcess(label_dataset.path, out)
    try:
        assert api(again.url, "/api/progress")["answers"] == len(given)
        other = api(again.url, "/api/labeller")["labeller"]
        shown = api(again.url, f"/api/next?labeller={other}")
        assert (min(shown["left"], shown["right"]), max(shown["left"], shown["right"])) not in {
            (min(g[1], g[2]), max(g[1], g[2])) for g in given
        }  # the answered pairs are not asked again
        given.append((other, shown["left"], shown["right"], "same"))
        after = api(again.url, "/api/answer", dict(labeller=other, pair=shown["pair"],
                                                   answer="same"))  # fmt: skip
        assert after["progress"]["answers"] == len(given)
    finally:
        again.kill()
    assert live() == given
