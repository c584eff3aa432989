"""The loop shaper's web server: Python's ``http.server`` and a small JSON API.

Security (a local app that can write files, in the manner of Jupyter):

* binds ``127.0.0.1`` only;
* a random token (:func:`secrets.token_urlsafe`) is in the URL printed at start; the
  page is served only for ``/?token=...``, which also sets an HttpOnly, SameSite=Strict
  cookie; every other request needs the token in the cookie or in the
  ``X-Hydroqft-Token`` header;
* the ``Host`` header must be ``127.0.0.1:PORT`` or ``localhost:PORT`` and an
  ``Origin`` header, when present, the same origin (against DNS rebinding);
* POST bodies must be ``application/json`` of at most :data:`MAX_BODY` bytes, nested at
  most :data:`MAX_JSON_DEPTH` deep, and arrive within :data:`READ_TIMEOUT_S` seconds (a
  body shorter than its ``Content-Length`` is a 408, not a hang);
* a bad request gets a 4xx with ``{"error": "<one line>"}``, an unexpected failure a
  500 with one line; never a traceback, on the page or on the terminal;
* a bounded pool of :data:`WORKERS` threads answers the requests; connections beyond
  it wait in the queue (a listen backlog of :data:`BACKLOG`) instead of being reset;
* files are written only where the user asked (the ``--save`` path or the path typed
  in the page's save/export dialog, and the controllers file next to a saved design
  file), atomically.
"""

from __future__ import annotations

import hmac
import json
import mimetypes
import os
import secrets
import threading
import webbrowser
from concurrent.futures import ThreadPoolExecutor
from http import HTTPStatus
from http.cookies import SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlsplit

from hydroqft.budget import limit
from hydroqft.errors import HydroqftError
from hydroqft.shaper.rigjob import RIG_ROUTES, RigDesignRunner
from hydroqft.shaper.state import ShaperSession

__all__ = ["BACKLOG", "MAX_BODY", "MAX_JSON_DEPTH", "READ_TIMEOUT_S", "WORKERS",
           "ShaperHandle", "serve"]

#: largest accepted request body, bytes (:data:`hydroqft.budget.LIMITS`)
MAX_BODY = int(limit("shaper request body").high)
#: deepest accepted nesting of a JSON body (:data:`hydroqft.budget.LIMITS`)
MAX_JSON_DEPTH = int(limit("shaper JSON depth").high)
#: seconds a connection may stay silent while a request or its body is read
READ_TIMEOUT_S = 10.0
#: threads answering requests (more connections queue)
WORKERS = 8
#: connections the kernel holds while every worker is busy
BACKLOG = 128
#: name of the token cookie
COOKIE = "hqft_token"
#: files served from the package's ``static`` folder
STATIC_FILES = ("app.js", "views.js", "app.css")


class RequestError(HydroqftError):
    """A request the server refuses (carries the HTTP status)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def json_depth(raw: bytes) -> int:
    """How deep the arrays and objects of the JSON text `raw` nest (strings skipped).

    Parameters
    ----------
    raw : bytes
        JSON text.

    Returns
    -------
    int
        0 for a scalar, 1 for ``{}`` or ``[]``, ...
    """
    depth = deepest = 0
    in_string = escaped = False
    for c in raw.decode("utf-8", errors="replace"):
        if in_string:
            if escaped:
                escaped = False
            elif c == "\\":
                escaped = True
            elif c == '"':
                in_string = False
        elif c == '"':
            in_string = True
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
    return deepest


class _Server(ThreadingHTTPServer):
    """A threading HTTP server with a bounded pool: each accepted connection is queued
    to one of :data:`WORKERS` threads; errors of a connection are one line (verbose
    only), never a traceback on the terminal."""

    request_queue_size = BACKLOG
    daemon_threads = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.pool = ThreadPoolExecutor(max_workers=WORKERS,
                                       thread_name_prefix="hydroqft-shaper-worker")
        super().__init__(*args, **kwargs)

    def process_request(self, request: Any, client_address: Any) -> None:
        try:
            self.pool.submit(self.process_request_thread, request, client_address)
        except RuntimeError:             # the pool is shut down: the server is stopping
            self.shutdown_request(request)

    def handle_error(self, request: Any, client_address: Any) -> None:
        app = getattr(self, "app", None)
        if app is not None and app.verbose:
            import sys

            exc = sys.exc_info()[1]
            print(f"hydroqft shaper: connection from {client_address[0]}: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)

    def server_close(self) -> None:
        super().server_close()
        self.pool.shutdown(wait=False, cancel_futures=True)


def _static(name: str) -> bytes:
    return resources.files("hydroqft.shaper").joinpath("static", name).read_bytes()


class _Handler(BaseHTTPRequestHandler):
    server_version = "hydroqft-shaper"
    sys_version = ""
    protocol_version = "HTTP/1.1"
    timeout = READ_TIMEOUT_S        # socket timeout of every read (request line, body)

    # -------------------------------------------------------------- plumbing
    @property
    def app(self) -> ShaperHandle:
        return self.server.app  # type: ignore[attr-defined]

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - stdlib name
        if self.app.verbose:
            super().log_message(format, *args)

    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Content-Security-Policy",
                         "default-src 'self'; img-src 'self' data: blob:; "
                         "style-src 'self'; script-src 'self'; connect-src 'self'; "
                         "frame-ancestors 'none'")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def send_error(self, code: int, message: str | None = None,
                   explain: str | None = None) -> None:
        """The stdlib's own refusals (a malformed request line, headers too long) as
        one-line JSON too."""
        self.close_connection = True
        try:
            phrase = HTTPStatus(code).phrase
        except ValueError:
            phrase = "error"
        self._error(code, message or phrase)

    def _json(self, status: int, obj: Any) -> None:
        body = json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
        self._send(status, body, "application/json; charset=utf-8")

    def _error(self, status: int, message: str) -> None:
        line = (message.strip().splitlines() or ["error"])[0][:500]
        self._json(status, {"error": line})

    # -------------------------------------------------------------- checks
    def _check_host(self) -> None:
        port = self.app.port
        host = self.headers.get("Host", "")
        allowed = {f"127.0.0.1:{port}", f"localhost:{port}"}
        if host not in allowed:
            raise RequestError(403, f"Host {host!r} refused: use http://127.0.0.1:{port}/")
        origin = self.headers.get("Origin")
        if origin is not None and origin not in {f"http://{h}" for h in allowed}:
            raise RequestError(403, f"Origin {origin!r} refused: cross-origin requests are "
                                    "not allowed")

    def _token_ok(self, query_token: str | None = None) -> bool:
        want = self.app.token
        given = [query_token, self.headers.get("X-Hydroqft-Token")]
        cookie = SimpleCookie()
        try:
            cookie.load(self.headers.get("Cookie", ""))
        except Exception:  # noqa: BLE001 - a malformed cookie is no token
            cookie = SimpleCookie()
        if COOKIE in cookie:
            given.append(cookie[COOKIE].value)
        return any(g is not None and hmac.compare_digest(g.encode(), want.encode())
                   for g in given)

    def _body(self) -> dict:
        ctype = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            raise RequestError(400, "Content-Length is not a number") from None
        if n > MAX_BODY:
            if n <= 8 * MAX_BODY:      # read it away so that the client sees the answer
                left = n
                while left > 0:
                    chunk = self.rfile.read(min(left, 1 << 16))
                    if not chunk:
                        break
                    left -= len(chunk)
            raise RequestError(413, f"request body of {n} bytes is over the limit of "
                                    f"{MAX_BODY} bytes")
        if n < 0:
            raise RequestError(400, "negative Content-Length")
        try:
            raw = self.rfile.read(n) if n else b""
        except TimeoutError:
            raise RequestError(408, f"the request body did not arrive within "
                                    f"{READ_TIMEOUT_S:g} s (shorter than its Content-Length "
                                    f"of {n} bytes?)") from None
        if len(raw) < n:
            raise RequestError(400, f"the request body has {len(raw)} bytes, fewer than its "
                                    f"Content-Length of {n}")
        if not raw:
            return {}
        if ctype != "application/json":
            raise RequestError(415, "send the request body as application/json")
        if json_depth(raw) > MAX_JSON_DEPTH:
            raise RequestError(400, f"the JSON body nests more than {MAX_JSON_DEPTH} levels "
                                    "deep")
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise RequestError(400, f"bad JSON body: {str(exc).splitlines()[0]}") from None
        if not isinstance(data, dict):
            raise RequestError(400, "the JSON body must be an object")
        return data

    # -------------------------------------------------------------- dispatch
    def _handle(self, method: str) -> None:
        try:
            self._check_host()
            url = urlsplit(self.path)
            q = parse_qs(url.query)
            if method == "GET" and url.path in ("/", "/index.html"):
                token = (q.get("token") or [None])[0]
                if not self._token_ok(token):
                    raise RequestError(403, "missing or wrong token: open the URL printed by "
                                            "hydroqft qft shape")
                cookie = (f"{COOKIE}={self.app.token}; HttpOnly; SameSite=Strict; Path=/")
                self._send(200, _static("index.html"), "text/html; charset=utf-8",
                           {"Set-Cookie": cookie})
                return
            if not self._token_ok():
                raise RequestError(403, "missing or wrong token: open the URL printed by "
                                        "hydroqft qft shape")
            if method == "GET" and url.path.startswith("/static/"):
                name = url.path[len("/static/"):]
                if name not in STATIC_FILES:
                    raise RequestError(404, f"no file {name!r}")
                ctype = mimetypes.guess_type(name)[0] or "application/octet-stream"
                if ctype.startswith("text/") or ctype.endswith("javascript"):
                    ctype += "; charset=utf-8"
                self._send(200, _static(name), ctype)
                return
            if not url.path.startswith("/api/"):
                raise RequestError(404, f"no page {url.path!r}")
            route = url.path[len("/api/"):]
            data = self._body() if method == "POST" else {}
            self._json(200, self.app.api(method, route, data))
        except RequestError as exc:
            self._drain()
            self._error(exc.status, str(exc))
        except HydroqftError as exc:
            self._error(400, str(exc))
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            self.close_connection = True
        except OSError as exc:    # a file the request names (save, export) cannot be written
            self._error(500, f"cannot write or read a file: {exc.strerror or exc}")
        except Exception as exc:  # noqa: BLE001 - one line to the page, never a traceback
            self._error(500, f"internal error: {type(exc).__name__}: {exc}")

    def _drain(self) -> None:
        """Refused requests close the connection (their body is not read)."""
        self.close_connection = True

    def do_GET(self) -> None:  # noqa: N802 - stdlib name
        self._handle("GET")

    def do_HEAD(self) -> None:  # noqa: N802 - stdlib name
        self._handle("GET")

    def do_POST(self) -> None:  # noqa: N802 - stdlib name
        self._handle("POST")

    def do_PUT(self) -> None:  # noqa: N802 - stdlib name
        self._drain()
        self._error(405, "method not allowed: use GET or POST")

    do_DELETE = do_PATCH = do_OPTIONS = do_PUT


class ShaperHandle:
    """A running loop shaper (what :func:`serve` and :func:`hydroqft.qft.shape` return).

    Parameters
    ----------
    session : ShaperSession
        The design's session.
    port : int
        TCP port on 127.0.0.1 (0: a free one).
    verbose : bool
        Log every request on stderr.

    Attributes
    ----------
    url : str
        The page's address with its token (open it in a browser).
    token : str
        The access token.
    port : int
        The port bound.
    rig_design : RigDesignRunner
        The "design through the rig" jobs (:mod:`hydroqft.shaper.rigjob`).
    """

    def __init__(self, session: ShaperSession, port: int = 0, verbose: bool = False):
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise HydroqftError(f"port must be an integer in [0, 65535], got {port!r}")
        self.session = session
        self.rig_design = RigDesignRunner(session)
        self.verbose = verbose
        self.token = secrets.token_urlsafe(24)
        try:
            self.httpd = _Server(("127.0.0.1", port), _Handler)
        except OSError as exc:
            raise HydroqftError(f"cannot listen on 127.0.0.1:{port}: {exc.strerror}; choose "
                                "another --port (0: any free one)") from None
        self.httpd.app = self  # type: ignore[attr-defined]
        self.port = int(self.httpd.server_address[1])
        self.url = f"http://127.0.0.1:{self.port}/?token={self.token}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, name="hydroqft-shaper",
                                       daemon=True)
        self.thread.start()

    def __repr__(self) -> str:
        return f"<hydroqft loop shaper of {self.session.design.name!r} at {self.url}>"

    def _repr_html_(self) -> str:
        return f'<a href="{self.url}" target="_blank">hydroqft loop shaper: ' \
               f'{self.session.design.name}</a>'

    def open_browser(self) -> bool:
        """Open :attr:`url` in the system's web browser.

        Returns
        -------
        bool
            Whether a browser was found.
        """
        return webbrowser.open(self.url)

    def stop(self) -> None:
        """Stop serving and free the port (a running auto-shape or rig design is
        cancelled)."""
        job = self.session.job
        if job is not None:
            job.cancel()
        self.rig_design.cancel()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=5)

    def wait(self) -> None:
        """Block until :meth:`stop` is called (or Ctrl-C)."""
        while self.thread.is_alive():
            self.thread.join(timeout=0.5)

    # -------------------------------------------------------------- the API
    def api(self, method: str, route: str, data: dict) -> Any:
        """Answer one API request.

        Parameters
        ----------
        method : str
            ``"GET"`` or ``"POST"``.
        route : str
            The path after ``/api/``.
        data : dict
            The JSON body.

        Returns
        -------
        Any
            JSON-ready answer.
        """
        s = self.session
        get_routes = {"open": lambda: s.open_payload(),
                      "autoshape": lambda: {"state": "idle"} if s.job is None
                      else s.job.status(),
                      "rigdesign": self.rig_design.status}
        if method == "GET":
            if route in get_routes:
                return get_routes[route]()
            if route in POST_ROUTES:
                raise RequestError(405, f"/api/{route} takes POST")
            raise RequestError(404, f"no API /api/{route}")
        if route not in POST_ROUTES:
            if route in get_routes:
                raise RequestError(405, f"/api/{route} takes GET")
            raise RequestError(404, f"no API /api/{route}")
        unknown = set(data) - set(POST_ROUTES[route])
        if unknown:
            raise RequestError(400, f"/api/{route}: unknown field {sorted(unknown)[0]!r}; "
                                    f"fields: {', '.join(POST_ROUTES[route]) or 'none'}")
        if route in RIG_ROUTES:
            return self.rig_design.post(route, data)
        G = s.parse(data, "G", required=route not in ("autoshape/cancel",))
        F = s.parse(data, "F", required=False)
        if route == "evaluate":
            return s.evaluate(G, F, thesis=bool(data.get("thesis", False)))
        if route == "steps":
            return s.steps(G, F)
        if route == "prefilter":
            return s.prefilter(G, F)
        if route == "fit_prefilter":
            st = data.get("structure")
            if st is not None and not isinstance(st, str):
                raise RequestError(400, "structure must be a string")
            return s.fit_prefilter(G, st)
        if route == "autoshape":
            return s.start_autoshape(G, Fc=F)
        if route == "autoshape/cancel":
            if s.job is None:
                return {"state": "idle"}
            s.job.cancel()
            return s.job.status()
        if route in ("rig", "sweep"):
            sc = data.get("scenario")
            if not isinstance(sc, str):
                raise RequestError(400, "scenario must be a name, e.g. fig4.20")
            if route == "rig":
                return s.rig(G, F, sc)
            return s.sweep(G, F, sc, samples=data.get("samples", 20),
                           seed=data.get("seed", 0))
        if route == "save":
            return _save(s, G, F, data.get("path"))
        return _export(s, G, F, data.get("folder"))


def _save(s: ShaperSession, G: Any, F: Any, path: Any) -> dict[str, str]:
    """``/api/save``: the design file (and its controllers file) at `path`; a path that
    cannot be written is a 403 naming it."""
    if path is not None and not isinstance(path, str):
        raise RequestError(400, "path must be a string")
    from hydroqft.shaper.state import controllers_path

    try:
        saved = s.save(G, F, path or None)
    except OSError as exc:
        raise RequestError(403, f"cannot save to {path or s.save_path}: "
                                f"{exc.strerror or exc}; choose a writable folder") from None
    return {"path": saved, "controllers_path": str(controllers_path(saved))}


def _export(s: ShaperSession, G: Any, F: Any, folder: Any) -> dict[str, Any]:
    """``/api/export_c``: the C files in `folder`; one that cannot be written is a 403."""
    if not isinstance(folder, str) or not folder.strip():
        raise RequestError(400, "folder must be a folder path")
    try:
        files = s.export_c(G, F, folder)
    except OSError as exc:
        raise RequestError(403, f"cannot export to {folder}: {exc.strerror or exc}; "
                                "choose a writable folder") from None
    return {"files": files, "sample_rate_hz": s.sample_rate}


#: POST routes and their accepted fields
POST_ROUTES = {
    "evaluate": ("G", "F", "thesis"), "steps": ("G", "F"), "prefilter": ("G", "F"),
    "fit_prefilter": ("G", "structure"), "autoshape": ("G", "F"), "autoshape/cancel": (),
    "rig": ("G", "F", "scenario"), "sweep": ("G", "F", "scenario", "samples", "seed"),
    "save": ("G", "F", "path"), "export_c": ("G", "F", "folder"), **RIG_ROUTES,
}


def serve(design, *, rig: Any = None, box: Any = None, port: int = 0,
          open_browser: bool = False, save_path: str | os.PathLike | None = None,
          verbose: bool = False, rig_name: str | None = None) -> ShaperHandle:
    """Open a design in the loop shaper and serve it on 127.0.0.1 (returns at once).

    Parameters
    ----------
    design : DesignProblem, str or path-like
        The design problem (a :class:`~hydroqft.qft.problem.DesignProblem`, or a design
        file or shipped name, loaded at the rig's rate).
    rig : ActuatorParameters, str or path-like, optional
        The actuator of the rig runs, sweeps, rig design and C export: parameters, a
        parameter TOML file or a built-in rig name; its ``f_samp`` is the loop's rate
        (default: the built-in default actuator).
    box : UncertaintyBox, str, path-like or mapping, optional
        The box of the sweeps and the rig design (default: the thesis table of the loop,
        centred on a user's rig).
    port : int
        TCP port (0: any free one).
    open_browser : bool
        Open the page in the system's browser.
    save_path : str or path-like, optional
        Where "save" writes the design file (default ``<name>_shaped.toml`` in the
        current folder; the page can choose another); the controllers file goes next
        to it.
    verbose : bool
        Log every request on stderr.
    rig_name : str, optional
        How the page names the rig (default: the file's name).

    Returns
    -------
    ShaperHandle
        ``.url`` (with the token) and ``.stop()``.
    """
    session = ShaperSession(design, rig=rig, box=box, save_path=save_path, rig_name=rig_name)
    handle = ShaperHandle(session, port, verbose)
    if open_browser:
        handle.open_browser()
    return handle
