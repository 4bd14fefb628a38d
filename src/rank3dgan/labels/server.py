"""The labelling page's web server: a stdlib ``ThreadingHTTPServer`` in front of a `LabelSession`.

    server = start_label_server(LabelSession("data/", "athletic", "answers.csv"))
    print(server.url)        # open it in a browser
    server.serve_forever()   # until Ctrl-C (or server.stop() from another thread)

Routes (JSON unless said otherwise)::

    GET  /                        the page (page.html, with the question and picture size)
    GET  /api/labeller            {"labeller": a fresh id}
    GET  /api/next?labeller=ID    that labeller's pending pair (LabelSession.next_pair)
    POST /api/answer              {labeller, pair, answer} -> the next pair (LabelSession.answer)
    POST /api/undo                {labeller} -> the pair taken back, pending again
    GET  /api/progress            LabelSession.progress()
    GET  /mesh/K.png?az=DEG       PNG of mesh K, the camera turned DEG degrees (MeshPictures)

A bad request (an unknown route, bad JSON, an unknown mesh, a `LabelError`) gets a 4xx answer
``{"error": message}``; an unexpected failure a 500 with the same shape, its traceback going to
the server's stderr, never to the page. Each request runs on its own thread; the session locks.
"""

from __future__ import annotations

import json
import math
import queue
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np

from rank3dgan.labels.pictures import DEFAULT_SIZE, MeshPictures
from rank3dgan.labels.session import LabelError, LabelSession

MAX_BODY = 16 * 1024
"""Largest request body taken, in bytes (an answer is well under 200)."""
DRAIN_LIMIT = 1 << 20
"""A refused request's unread body up to this size is read and dropped before the answer, so the
client gets the error rather than a reset connection."""
IMAGE_MAX_AGE = 24 * 3600
"""Seconds a browser may keep a picture; its URL names the dataset's content hash."""


class RequestError(Exception):
    """A request the server refuses; ``status`` is the HTTP status, the message goes to the page."""

    def __init__(self, status: HTTPStatus, message: str) -> None:
        super().__init__(message)
        self.status = status


def _json_default(value: Any) -> Any:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def render_page(session: LabelSession, pictures: MeshPictures) -> bytes:
    """page.html with the session's settings in place of its ``"__CONFIG__"`` placeholder."""
    config = {
        "question": session.question,
        "attribute": session.attribute,
        "meshes": len(pictures),
        "width": pictures.width,
        "height": pictures.size,
        "version": str(session.dataset.meta.get("content_hash", ""))[:16],
    }
    # "<" escaped so that no text of the question can close the <script> element.
    literal = json.dumps(config).replace("<", "\\u003c")
    page = resources.files("rank3dgan.labels").joinpath("page.html").read_text("utf-8")
    if '"__CONFIG__"' not in page:
        raise RuntimeError('page.html lost its "__CONFIG__" placeholder')
    return page.replace('"__CONFIG__"', literal, 1).encode("utf-8")


class PictureWarmer:
    """Draws the pictures a labeller may see next while they look at the current pair.

    After each pair the server hands out, a background thread waits until the page has fetched
    that pair's two pictures (so warming never delays what is on screen), then draws the
    pictures of `LabelSession.upcoming` at the azimuth last asked for. A newer request
    supersedes an older one.
    """

    WAIT_S = 2.0

    def __init__(self, session: LabelSession, pictures: MeshPictures) -> None:
        self.session = session
        self.pictures = pictures
        self.azimuth = 0.0
        self._queue: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="label-warm", daemon=True)
        self._thread.start()

    def request(self, labeller: str, question: dict) -> None:
        self._queue.put((labeller, [question["left"], question["right"]]))

    def stop(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=5)

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            labeller, current = item
            deadline = time.monotonic() + self.WAIT_S
            azimuth = self.azimuth
            while time.monotonic() < deadline and self._queue.empty():
                if all(self.pictures.cached(k, azimuth) for k in current):
                    break
                time.sleep(0.01)
            try:
                for k in self.session.upcoming(labeller):
                    if not self._queue.empty():
                        break
                    self.pictures.png(k, self.azimuth)
            except Exception:  # a warm-up failure must not stop the server; the page asks again
                traceback.print_exc(file=sys.stderr)


class _Server(ThreadingHTTPServer):
    """The HTTP server with the session, pictures and page its handlers use."""

    daemon_threads = True
    session: LabelSession
    pictures: MeshPictures
    warmer: PictureWarmer
    page: bytes
    verbose: bool

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A client that went away is not news; anything else is printed on stderr."""
        if isinstance(sys.exc_info()[1], ConnectionError):
            return
        print(f"label server: error serving {client_address}:", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)


class _Server6(_Server):
    address_family = socket.AF_INET6


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"
    server_version = "rank3dgan-label"

    # ------------------------------------------------------------------------------------------
    # Plumbing

    def log_message(self, format: str, *args: Any) -> None:
        if self.server.verbose:
            super().log_message(format, *args)

    def _send(self, status: int, body: bytes, content_type: str, cache: str = "no-store") -> None:
        self.send_response(status)
        if status >= 400:  # after a refusal start afresh (a body over DRAIN_LIMIT stays unread)
            self.send_header("Connection", "close")
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", cache)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """The stdlib's refusals (a malformed request line, an unknown method) as JSON too."""
        try:
            phrase = HTTPStatus(code).phrase
        except ValueError:
            phrase = "error"
        self.close_connection = True
        self._send_json(code, {"error": message or phrase})

    def _send_json(self, status: int, value: Any) -> None:
        body = json.dumps(value, default=_json_default).encode("utf-8")
        self._send(status, body, "application/json")

    def _body(self) -> dict[str, Any]:
        """The request's JSON object."""
        length = self.headers.get("Content-Length")
        if length is None:
            raise RequestError(HTTPStatus.LENGTH_REQUIRED, "the request needs a Content-Length")
        try:
            size = int(length)
        except ValueError:
            raise RequestError(HTTPStatus.BAD_REQUEST, f"bad Content-Length {length!r}") from None
        if size < 0 or size > MAX_BODY:
            raise RequestError(
                HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"request body over {MAX_BODY} bytes"
            )
        raw = self.rfile.read(size)
        self._body_pending = False
        try:
            value = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise RequestError(HTTPStatus.BAD_REQUEST, f"the body is not JSON: {error}") from None
        if not isinstance(value, dict):
            raise RequestError(HTTPStatus.BAD_REQUEST, "the body must be a JSON object")
        return value

    @staticmethod
    def _field(values: dict[str, Any], name: str) -> str:
        value = values.get(name)
        if isinstance(value, list):  # a query string's values come as lists
            value = value[0] if value else None
        if value is None or value == "":
            raise RequestError(HTTPStatus.BAD_REQUEST, f"{name} is missing")
        if not isinstance(value, str):
            raise RequestError(HTTPStatus.BAD_REQUEST, f"{name} must be a string, got {value!r}")
        return value

    def _drain(self) -> None:
        """Read and drop the body of a request answered without it."""
        try:
            left = int(self.headers.get("Content-Length") or 0) if self._body_pending else 0
        except ValueError:
            return
        if 0 < left <= DRAIN_LIMIT:
            while left > 0:
                chunk = self.rfile.read(min(left, 1 << 16))
                if not chunk:
                    break
                left -= len(chunk)
        self._body_pending = False

    def _dispatch(self, method: str) -> None:
        self._body_pending = True
        url = urlsplit(self.path)
        query = parse_qs(url.query, keep_blank_values=True)
        try:
            route = self._route(method, url.path)
            if route is None:
                raise RequestError(HTTPStatus.NOT_FOUND, f"no such page: {method} {url.path}")
            route(url.path, query)
        except RequestError as error:
            self._drain()
            self._send_json(error.status, {"error": str(error)})
        except LabelError as error:
            self._drain()
            self._send_json(HTTPStatus.BAD_REQUEST, {"error": str(error)})
        except ConnectionError:
            self.close_connection = True
        except Exception as error:  # the page gets a message, stderr the trace
            print(f"label server: {method} {self.path} failed:", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
            message = f"the server failed on this request ({type(error).__name__}: {error})"
            self._drain()
            self._send_json(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": message})

    def _route(self, method: str, path: str) -> Callable[[str, dict], None] | None:
        """The handler of ``method path``, None for an unknown path; RequestError(405) for a
        known path asked with the wrong method."""
        routes = {
            "/": ("GET", self._page),
            "/index.html": ("GET", self._page),
            "/api/labeller": ("GET", self._labeller),
            "/api/next": ("GET", self._next),
            "/api/progress": ("GET", self._progress),
            "/api/answer": ("POST", self._answer),
            "/api/undo": ("POST", self._undo),
            "/favicon.ico": ("GET", self._no_icon),
        }
        if path.startswith("/mesh/"):
            wanted, handler = "GET", self._mesh
        elif path in routes:
            wanted, handler = routes[path]
        else:
            return None
        if method != wanted and not (method == "HEAD" and wanted == "GET"):
            raise RequestError(
                HTTPStatus.METHOD_NOT_ALLOWED, f"{path} takes {wanted}, not {method}"
            )
        return handler

    def do_GET(self) -> None:  # the stdlib's name
        self._dispatch("GET")

    def do_HEAD(self) -> None:
        self._dispatch("HEAD")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def do_PUT(self) -> None:
        self._dispatch("PUT")

    def do_DELETE(self) -> None:
        self._dispatch("DELETE")

    # ------------------------------------------------------------------------------------------
    # Routes

    def _page(self, path: str, query: dict) -> None:
        self._send(HTTPStatus.OK, self.server.page, "text/html; charset=utf-8")

    def _no_icon(self, path: str, query: dict) -> None:
        self.send_response(HTTPStatus.NO_CONTENT)
        self.send_header("Content-Length", "0")
        self.end_headers()

    def _labeller(self, path: str, query: dict) -> None:
        self._send_json(HTTPStatus.OK, {"labeller": self.server.session.new_labeller()})

    def _question(self, labeller: str, question: dict) -> None:
        self._send_json(HTTPStatus.OK, question)
        self.server.warmer.request(labeller, question)

    def _next(self, path: str, query: dict) -> None:
        labeller = self._field(query, "labeller")
        self._question(labeller, self.server.session.next_pair(labeller))

    def _progress(self, path: str, query: dict) -> None:
        self._send_json(HTTPStatus.OK, self.server.session.progress())

    def _answer(self, path: str, query: dict) -> None:
        body = self._body()
        labeller, pair, answer = (
            self._field(body, name) for name in ("labeller", "pair", "answer")
        )
        self._question(labeller, self.server.session.answer(labeller, pair, answer))

    def _undo(self, path: str, query: dict) -> None:
        labeller = self._field(self._body(), "labeller")
        self._question(labeller, self.server.session.undo(labeller))

    def _mesh(self, path: str, query: dict) -> None:
        pictures = self.server.pictures
        name = path[len("/mesh/") :]
        stem = name[: -len(".png")] if name.endswith(".png") else None
        if stem is None or not stem.isdigit():
            raise RequestError(
                HTTPStatus.NOT_FOUND, f"no such picture {path!r}; pictures are /mesh/K.png?az=DEG"
            )
        k = int(stem)
        if k >= len(pictures):
            raise RequestError(
                HTTPStatus.NOT_FOUND,
                f"mesh {k} is not in the dataset (indices 0..{len(pictures) - 1})",
            )
        text = (query.get("az") or ["0"])[0]
        try:
            azimuth = float(text)
        except ValueError:
            azimuth = math.nan
        if not math.isfinite(azimuth):
            raise RequestError(
                HTTPStatus.BAD_REQUEST, f"az must be a number of degrees, got {text!r}"
            )
        png = pictures.png(k, azimuth)
        self.server.warmer.azimuth = azimuth
        self._send(HTTPStatus.OK, png, "image/png", cache=f"max-age={IMAGE_MAX_AGE}")


@dataclass
class LabelServer:
    """A running label server (see `start_label_server`)."""

    httpd: _Server
    thread: threading.Thread
    host: str
    port: int
    _stopped: threading.Event

    @property
    def url(self) -> str:
        """The page's address, e.g. ``http://127.0.0.1:8765/``."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def session(self) -> LabelSession:
        return self.httpd.session

    @property
    def pictures(self) -> MeshPictures:
        return self.httpd.pictures

    def serve_forever(self) -> None:
        """Block until `stop` is called from another thread, or Ctrl-C (which stops)."""
        try:
            while not self._stopped.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop serving and close the socket; safe to call twice."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        self.httpd.warmer.stop()
        self.httpd.shutdown()
        self.thread.join()
        self.httpd.server_close()


def start_label_server(
    session: LabelSession,
    host: str = "127.0.0.1",
    port: int = 0,
    pictures: MeshPictures | None = None,
    size: int = DEFAULT_SIZE,
    verbose: bool = False,
) -> LabelServer:
    """Serve the labelling page of a session on a background thread.

    Args:
        session: the `LabelSession` whose questions the page asks.
        host: the address to bind; the default serves this computer only. ``0.0.0.0``
            serves the network (anyone who reaches the port can add answers).
        port: the TCP port; 0 picks a free one (see ``.url``).
        pictures: the mesh pictures; ``None`` draws the session's dataset at ``size``.
        size: picture height in pixels when ``pictures`` is None.
        verbose: log one line per request on stderr.

    Returns:
        The running `LabelServer`; call ``.serve_forever()`` to block, ``.stop()`` to end.

    Raises:
        OSError: the port is taken or the host cannot be bound (the message names them).
    """
    if pictures is None:
        pictures = MeshPictures.for_dataset(session.dataset, size=size)
    if len(pictures) != len(session.dataset):
        raise ValueError(
            f"pictures show {len(pictures)} meshes but the dataset has {len(session.dataset)}"
        )
    try:
        server_class = _Server6 if ":" in host else _Server
        httpd = server_class((host, int(port)), _Handler)
    except OSError as error:
        raise OSError(
            error.errno, f"cannot serve on {host}:{port} ({error.strerror}); pick another --port"
        ) from None
    httpd.session = session
    httpd.pictures = pictures
    httpd.warmer = PictureWarmer(session, pictures)
    httpd.page = render_page(session, pictures)
    httpd.verbose = verbose
    bound_host, bound_port = httpd.server_address[:2]
    thread = threading.Thread(
        target=httpd.serve_forever, kwargs={"poll_interval": 0.2}, name="label-server", daemon=True
    )
    thread.start()
    return LabelServer(httpd, thread, str(bound_host), int(bound_port), threading.Event())
