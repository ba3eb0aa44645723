"""The web face of ``fantrack review``: a small HTTP server on 127.0.0.1.

Python's standard library serves it (no web framework): the page and its
script from the package, frames as JPEG on request, the run's tracks and
state as JSON, and changes as JSON POSTs to a :class:`ReviewSession`.

Only this machine can reach it (it listens on 127.0.0.1), and only a page
that knows the random token printed at start (in the URL, as Jupyter does)
may use it; a request naming a foreign Host (DNS rebinding) or sent from a
foreign Origin is refused. Bad requests are answered 4xx with a JSON
``{"error": ...}`` saying what was wrong; only a fault of fantrack's own is a
500.
"""
from __future__ import annotations

import hmac
import http.server
import json
import mimetypes
import os
import re
import secrets
import socketserver
import sys
import threading
import traceback
import urllib.parse
from importlib import resources

from fantrack._validation import InputError, InputTypeError
from fantrack.review.edits import Conflict
from fantrack.review.session import Busy

__all__ = ["ReviewServer", "MAX_BODY"]

#: Largest request body taken (bytes): a change is a few hundred.
MAX_BODY = 1 << 20
#: Seconds a connection may stay silent before it is closed.
REQUEST_TIMEOUT = 20.0

#: The page's own files, served from the package.
STATIC = {"review.js": "text/javascript", "review.css": "text/css"}

_FRAME = re.compile(r"/api/frame/(\d{1,9})\.jpg")
_FILE = re.compile(r"/files/([A-Za-z0-9_][A-Za-z0-9_.-]{0,200})")


class _HTTPError(Exception):
    def __init__(self, status, message):
        super().__init__(message)
        self.status = status


class ReviewServer(socketserver.ThreadingMixIn, http.server.HTTPServer):
    """Serve ``session`` on 127.0.0.1:``port`` (0: a free port).

    Attributes
    ----------
    url : str
        The address to open, with its token.
    token : str

    Examples
    --------
    >>> import json, os, tempfile, urllib.request
    >>> from fantrack import synthetic, track
    >>> from fantrack.io.export import write_outputs
    >>> from fantrack.review.session import ReviewSession
    >>> seq, folder = synthetic.runner(length=8, seed=1), tempfile.mkdtemp()
    >>> frames = os.path.join(folder, "frames.npy")
    >>> np.save(frames, seq.frames)
    >>> _ = write_outputs(folder, track(seq.frames, seq.points[:3]), None, source=frames,
    ...                   pictures=False, extra={"input_path": frames})
    >>> server = ReviewServer(ReviewSession.of_run(folder))
    >>> _ = server.start()
    >>> with urllib.request.urlopen(server.url.replace("/?", "/api/state?")) as reply:
    ...     json.load(reply)["n_frames"]
    8
    >>> server.stop()
    """

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, session, port=0, token=None):
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
            raise InputError(f"port={port!r}: 0 (any free port) to 65535")
        self.session = session
        self.token = token or secrets.token_hex(24)
        try:
            super().__init__(("127.0.0.1", port), _Handler)
        except OSError as exc:
            raise OSError(f"cannot listen on 127.0.0.1:{port} ({exc.strerror or exc})") from None
        self.port = self.server_address[1]
        self.hosts = {f"127.0.0.1:{self.port}", f"localhost:{self.port}"}
        self.origins = {f"http://{h}" for h in self.hosts}
        self.url = f"http://127.0.0.1:{self.port}/?token={self.token}"
        self.quiet = False

    def start(self):
        """Serve in a background thread (for tests and notebooks); returns it."""
        thread = threading.Thread(target=self.serve_forever, name="fantrack-review-server",
                                  daemon=True)
        thread.start()
        return thread

    def stop(self):
        self.shutdown()
        self.server_close()


class _Handler(http.server.BaseHTTPRequestHandler):
    server_version = "fantrack-review"
    protocol_version = "HTTP/1.1"
    # Seconds a connection may stay silent (a request line, its headers or a
    # body shorter than its Content-Length) before it is closed: no client
    # holds a thread for long.
    timeout = REQUEST_TIMEOUT

    def log_message(self, format, *args):     # noqa: A002 (the base class's name)
        if not self.server.quiet and os.environ.get("FANTRACK_REVIEW_LOG"):
            super().log_message(format, *args)

    def do_GET(self):
        self._answer("GET")

    def do_POST(self):
        self._answer("POST")

    def do_PUT(self):
        self._json(405, {"error": f"method {self.command} not allowed: GET or POST"})

    do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = do_PUT

    def send_error(self, code, message=None, explain=None):
        # The base class answers a method it has no do_ for with 501: that is
        # the client's mistake here, not the server's.
        super().send_error(405 if code == 501 else code, message, explain)

    # ------------------------------------------------------------- dispatch
    def _answer(self, method):
        try:
            path, query = self._checked()
            if method == "GET":
                self._get(path, query)
            else:
                self._post(path)
        except _HTTPError as exc:
            self._json(exc.status, {"error": str(exc)})
        except Conflict as exc:
            self._json(409, {"error": str(exc), "version": self.server.session.version})
        except Busy as exc:
            self._json(409, {"error": str(exc)})
        except (InputError, InputTypeError) as exc:
            self._json(400, {"error": str(exc)})
        except (BrokenPipeError, ConnectionResetError):
            pass                                # the page went away
        except Exception as exc:                # a fault of ours: said so, and logged
            traceback.print_exc(file=sys.stderr)
            self._json(500, {"error": f"internal error: {type(exc).__name__}: {exc}"})

    def _checked(self):
        """The request's path and query once its Host, Origin and token pass."""
        host = self.headers.get("Host", "")
        if host not in self.server.hosts:
            raise _HTTPError(403, f"Host {host!r} refused: open the address fantrack review "
                                  f"printed")
        origin = self.headers.get("Origin")
        if origin is not None and origin not in self.server.origins:
            raise _HTTPError(403, f"Origin {origin!r} refused")
        parts = urllib.parse.urlsplit(self.path)
        query = urllib.parse.parse_qs(parts.query, keep_blank_values=True)
        token = self.headers.get("X-Fantrack-Token") or (query.get("token") or [""])[0]
        if not hmac.compare_digest(token.encode(), self.server.token.encode()):
            raise _HTTPError(403, "missing or wrong token: open the address fantrack review "
                                  "printed, token included")
        return urllib.parse.unquote(parts.path), query

    def _get(self, path, query):
        session = self.server.session
        if path in ("/", "/index.html"):
            page = _static("index.html").decode().replace("{{TOKEN}}", self.server.token)
            return self._send(200, page.encode(), "text/html; charset=utf-8")
        if path.startswith("/static/"):
            name = path[len("/static/"):]
            if name not in STATIC:
                raise _HTTPError(404, f"no such file {path!r}")
            return self._send(200, _static(name), STATIC[name] + "; charset=utf-8")
        if path == "/api/state":
            return self._json(200, session.state())
        if path == "/api/tracks":
            if "point" in query or "start" in query or "stop" in query:
                return self._json(200, session.tracks(
                    _one(query, "point") if "point" in query else None,
                    _number(query, "start", 0), _number(query, "stop", session.n_frames)))
            return self._json(200, session.tracks())
        if path == "/api/changes":
            return self._json(200, session.changes_since(_number(query, "since", None)))
        if path == "/api/job":
            job = session.job
            return self._json(200, {"job": job.as_dict() if job else None,
                                    "version": session.version})
        match = _FRAME.fullmatch(path)
        if match:
            index = int(match.group(1))
            if index >= session.n_frames:
                raise _HTTPError(404, f"frame {index}: frames are 0 to {session.n_frames - 1}")
            data = session.frame_jpeg(index)
            if data is None:
                raise _HTTPError(404, f"frame {index} could not be decoded (the input is "
                                      f"damaged there)")
            return self._send(200, data, "image/jpeg", cache="private, max-age=86400")
        match = _FILE.fullmatch(path)
        if match:
            return self._file(match.group(1))
        if path.startswith(("/api/", "/files/")) or ".." in path:
            raise _HTTPError(404, f"no such resource {path!r}")
        raise _HTTPError(404, f"no such page {path!r}")

    def _file(self, name):
        """A file of the run folder that its result.json lists; nothing else."""
        session = self.server.session
        if name not in session.files():
            raise _HTTPError(404, f"{name!r} is not a file of this run")
        root = os.path.realpath(session.run_dir)
        path = os.path.realpath(os.path.join(root, name))
        if os.path.dirname(path) != root or not os.path.isfile(path):
            raise _HTTPError(404, f"{name!r} is not a file of this run")
        with open(path, "rb") as fh:
            data = fh.read()
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        return self._send(200, data, kind, extra={
            "Content-Disposition": f'attachment; filename="{name}"'})

    def _post(self, path):
        session = self.server.session
        body = self._body()
        actions = {
            "/api/move": lambda: {"version": session.move(
                _field(body, "version"), _field(body, "frame"), _field(body, "point"),
                _field(body, "x"), _field(body, "y"))},
            "/api/remove": lambda: {"version": session.remove(
                _field(body, "version"), _field(body, "frame"), _field(body, "point"))},
            "/api/undo": lambda: {"version": session.undo(_field(body, "version"))},
            "/api/redo": lambda: {"version": session.redo(_field(body, "version"))},
            "/api/retrack": lambda: {"job": session.retrack(
                _field(body, "version"), _field(body, "frame"), _field(body, "point"),
                direction=_field(body, "direction", "forward"),
                limit=_field(body, "limit", None)).as_dict()},
            "/api/save": lambda: {"job": session.save(_field(body, "version")).as_dict()},
            "/api/calibrate": lambda: {"job": session.save(
                _field(body, "version"), calibration=_field(body, "calibration")).as_dict()},
            "/api/cancel": lambda: {"job": session.cancel().as_dict()},
            "/api/start": lambda: {"job": session.start_tracking(
                _field(body, "points"), keyframes=body.get("keyframes")).as_dict()},
        }
        if path not in actions:
            if path in ("/api/state", "/api/tracks", "/api/job") or path == "/":
                raise _HTTPError(405, f"{path} answers GET only")
            raise _HTTPError(404, f"no such action {path!r}")
        self._json(200, actions[path]())

    def _body(self):
        kind = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if kind != "application/json":
            raise _HTTPError(415, f"Content-Type {kind or 'none'!r}: send application/json")
        length = self.headers.get("Content-Length")
        if length is None:
            raise _HTTPError(411, "Content-Length is required")
        try:
            length = int(length)
        except ValueError:
            raise _HTTPError(400, f"Content-Length {length!r} is not a number") from None
        if not 0 <= length <= MAX_BODY:
            raise _HTTPError(413, f"a body of {length} bytes: at most {MAX_BODY}")
        try:
            raw = self.rfile.read(length)
        except TimeoutError:
            self.close_connection = True
            raise _HTTPError(408, f"the body did not arrive: {length} bytes announced, none "
                                  f"more for {self.timeout:g} s") from None
        if len(raw) < length:
            self.close_connection = True
            raise _HTTPError(400, f"the body ended after {len(raw)} of the {length} bytes "
                                  f"its Content-Length announced")
        try:
            body = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise _HTTPError(400, f"the body is not JSON: {exc}") from None
        except RecursionError:
            raise _HTTPError(400, "the body is not JSON fantrack reads: nested too deeply") \
                from None
        if not isinstance(body, dict):
            raise _HTTPError(400, f"the body must be a JSON object, got {type(body).__name__}")
        return body

    # ------------------------------------------------------------- replies
    def _json(self, status, payload):
        self._send(status, json.dumps(payload, allow_nan=False).encode(),
                   "application/json", cache="no-store")

    def _send(self, status, data, kind, cache="no-store", extra=None):
        self.send_response(status)
        if status >= 400:
            # an unread body may still be on the line: never read it as a request
            self.close_connection = True
            self.send_header("Connection", "close")
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", cache)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Content-Security-Policy",
                         "default-src 'self'; img-src 'self' blob: data:; frame-ancestors 'none'")
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)


def _field(body, name, default=KeyError):
    if name in body:
        return body[name]
    if default is KeyError:
        raise _HTTPError(400, f"the body has no {name!r}")
    return default


def _one(query, name):
    values = query.get(name, [])
    if len(values) != 1:
        raise _HTTPError(400, f"give {name!r} once in the query")
    return values[0]


def _number(query, name, default):
    if name not in query:
        if default is None:
            raise _HTTPError(400, f"the query has no {name!r}")
        return default
    text = _one(query, name)
    try:
        return int(text)
    except ValueError:
        raise _HTTPError(400, f"{name}={text!r} is not an integer") from None


def _static(name):
    return resources.files("fantrack.review").joinpath("page", name).read_bytes()
