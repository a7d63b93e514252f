"""The HTTP server of the explorer's and the monitor's page (the standard library's
ThreadingHTTPServer: no web framework to keep up to date).

What it serves, and nothing else: its page, a fixed list of static files (its own, and
plotly.min.js from the installed plotly package), its JSON API and files inside its run
folders. Safety: it binds 127.0.0.1 unless a host is given, and then every request must
carry the token printed at start (in the URL as ?token=..., then as a cookie, as Jupyter
does); a POST must be JSON, so a page of another site cannot send one without a CORS
preflight, which is never granted; on the loopback address the Host header must name it
(no DNS rebinding). Nothing the page sends is evaluated: the API takes values, typed by
the app as `--set` types them.
"""
from __future__ import annotations

import errno
import hmac
import importlib.util
import ipaddress
import json
import secrets
import sys
import threading
import traceback
from collections.abc import Callable
from http import HTTPStatus
from http.cookies import CookieError, SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, quote, unquote, urlsplit

from fascdf.errors import UserError

STATIC = Path(__file__).resolve().parent / "static"
OWN_FILES = ("explorer.html", "monitor.html", "explorer.js", "monitor.js", "plots.js", "live_plots.js", "style.css")
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".json": "application/json", ".toml": "text/plain; charset=utf-8",
                 ".csv": "text/csv; charset=utf-8", ".png": "image/png", ".svg": "image/svg+xml",
                 ".pdf": "application/pdf", ".txt": "text/plain; charset=utf-8"}
#: plotly.js injects its styles; everything else comes from this server
PAGE_POLICY = ("default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
               "object-src 'none'; base-uri 'none'; frame-ancestors 'none'; form-action 'none'")
MAX_BODY = 1 << 20
COOKIE = "fascdf_token"
#: (status, JSON document) of an API call; None: no such route
Reply = tuple[int, Any] | None


def plotly_js() -> Path:
    """plotly.min.js as the installed plotly package ships it (UserError when it is not installed)."""
    spec = importlib.util.find_spec("plotly")
    path = Path(spec.origin).parent / "package_data" / "plotly.min.js" if spec and spec.origin else None
    if path is None or not path.is_file():
        raise UserError("fascdf", "plotly", "is not installed (the page's plots are drawn by plotly.js, which "
                        "the plotly package ships)", 'pip install "fascdf[explore]"')
    return path


class App:
    """What a page serves: override the routes."""

    page = "explorer.html"
    files_root: Path | None = None   # the run folders whose files /files/... serves

    def api_get(self, route: str) -> Reply:
        return None

    def api_post(self, route: str, body: Any) -> Reply:
        return None


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


class WebServer(ThreadingHTTPServer):
    # stop() finishes the replies in flight (server_close joins their threads): the monitor's last
    # reply, the run's end, was cut off when the run's process exited right after stopping
    daemon_threads = False
    block_on_close = True
    allow_reuse_address = True

    def __init__(self, app: App, host: str, port: int, token: str | None) -> None:
        super().__init__((host, port), Handler)
        self.app, self.token = app, token
        self.static = {name: STATIC / name for name in OWN_FILES} | {"plotly.min.js": plotly_js()}
        self.port = self.server_address[1]
        shown = "127.0.0.1" if host in ("", "0.0.0.0", "::") else host
        self.allowed_hosts = {f"{name}:{self.port}" for name in ("127.0.0.1", "localhost", "[::1]")} \
            if is_loopback(host) else None
        self.url = f"http://{shown}:{self.port}/" + (f"?token={quote(token)}" if token else "")
        self.thread: threading.Thread | None = None

    def start(self) -> WebServer:
        self.thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.5}, daemon=True,
                                       name="fascdf-web")
        self.thread.start()
        return self

    def stop(self) -> None:
        self.shutdown()
        self.server_close()


class Handler(BaseHTTPRequestHandler):
    server: WebServer
    server_version = "fascdf"
    sys_version = ""
    timeout = 10.0   # a client that sends nothing cannot hold stop() (it joins the handlers) longer

    def log_message(self, format: str, *args: Any) -> None:   # quiet: the console is the run's
        pass

    def _send(self, status: int, body: bytes, content_type: str, extra: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, status: int, document: Any) -> None:
        try:
            body = json.dumps(document, allow_nan=False).encode()
        except ValueError:
            status, body = 500, b'{"status": "failed", "message": "error: a value is not finite (a bug in fascdf)"}'
        self._send(status, body, "application/json", {"Cache-Control": "no-store"})

    def _refuse(self, status: HTTPStatus, text: str) -> None:
        self._send(status, (text + "\n").encode(), "text/plain; charset=utf-8")

    def _allowed(self, query: dict[str, list[str]]) -> tuple[bool, dict[str, str]]:
        """(may this request be served, the headers that remember its token)."""
        allowed = self.server.allowed_hosts
        if allowed is not None and self.headers.get("Host", "") not in allowed:
            return False, {}
        token = self.server.token
        if token is None:
            return True, {}
        given = (query.get("token") or [""])[0]
        if given and hmac.compare_digest(given, token):
            return True, {"Set-Cookie": f"{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/"}
        try:
            cookie = SimpleCookie(self.headers.get("Cookie", ""))
        except CookieError:
            return False, {}
        kept = cookie[COOKIE].value if COOKIE in cookie else ""
        return bool(kept) and hmac.compare_digest(kept, token), {}

    def do_HEAD(self) -> None:
        self.do_GET()

    def do_GET(self) -> None:
        parts = urlsplit(self.path)
        allowed, cookie = self._allowed(parse_qs(parts.query))
        if not allowed:
            return self._refuse(HTTPStatus.FORBIDDEN, "forbidden: open the URL fascdf printed (with its token)")
        route = unquote(parts.path)
        if route == "/":
            body = self.server.static[self.server.app.page].read_bytes()
            return self._send(200, body, CONTENT_TYPES[".html"],
                              {"Content-Security-Policy": PAGE_POLICY, "Cache-Control": "no-store", **cookie})
        if route.startswith("/static/") and route[len("/static/"):] in self.server.static:
            path = self.server.static[route[len("/static/"):]]
            cache = "max-age=3600" if path.name == "plotly.min.js" else "no-store"
            return self._send(200, path.read_bytes(), CONTENT_TYPES[path.suffix], {"Cache-Control": cache})
        if route.startswith("/api/"):
            return self._api(lambda: self.server.app.api_get(route[len("/api/"):]))
        if route.startswith("/files/"):
            return self._file(route[len("/files/"):])
        return self._refuse(HTTPStatus.NOT_FOUND, "not found")

    def _file(self, relative: str) -> None:
        """A file inside the app's run folders, never one outside them (.., links and all)."""
        root = self.server.app.files_root
        if root is None:
            return self._refuse(HTTPStatus.NOT_FOUND, "not found")
        base = root.resolve()
        path = (base / relative).resolve()
        if not path.is_relative_to(base) or not path.is_file() or path.suffix not in CONTENT_TYPES:
            return self._refuse(HTTPStatus.NOT_FOUND, "not found")
        return self._send(200, path.read_bytes(), CONTENT_TYPES[path.suffix], {"Cache-Control": "no-store"})

    def do_POST(self) -> None:
        parts = urlsplit(self.path)
        allowed, _ = self._allowed(parse_qs(parts.query))
        if not allowed:
            return self._refuse(HTTPStatus.FORBIDDEN, "forbidden: open the URL fascdf printed (with its token)")
        if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
            return self._refuse(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "send JSON (Content-Type: application/json)")
        try:
            length = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            length = -1
        if not 0 <= length <= MAX_BODY:
            return self._refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"a request body of at most {MAX_BODY} bytes")
        try:
            body = json.loads(self.rfile.read(length) or b"{}")
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            return self._json(400, {"status": "refused", "message": f"error: the request is not JSON ({error})"})
        route = unquote(parts.path)
        if not route.startswith("/api/"):
            return self._refuse(HTTPStatus.NOT_FOUND, "not found")
        return self._api(lambda: self.server.app.api_post(route[len("/api/"):], body))

    def _api(self, call: Callable[[], Reply]) -> None:
        try:
            reply = call()
        except UserError as error:
            return self._json(400, {"status": "refused", "message": f"error: {error}"})
        except OSError as error:
            where = f"{error.filename}: " if error.filename else ""
            return self._json(500, {"status": "failed", "message": f"error: {where}{error.strerror or error}"})
        except Exception:
            traceback.print_exc(file=sys.stderr)
            return self._json(500, {"status": "failed", "message": "error: internal error (a bug in fascdf; "
                                    "the traceback is on the console)"})
        if reply is None:
            return self._refuse(HTTPStatus.NOT_FOUND, "not found")
        return self._json(*reply)


def serve(app: App, host: str | None, port: int, option: str) -> WebServer:
    """The page's server on 127.0.0.1, or on `host` with a token (UserError when the port is taken)."""
    if not 0 <= port <= 65535:
        raise UserError(option, str(port), "is not a port", "give 1..65535, or 0 for any free port")
    token = secrets.token_urlsafe(24) if host is not None else None
    try:
        return WebServer(app, host if host is not None else "127.0.0.1", port, token)
    except OSError as error:
        if error.errno == errno.EADDRINUSE:
            raise UserError(option, str(port), "the port is in use", f"give another {option}, or 0 for any "
                            "free port") from None
        raise UserError(option, f"{host}:{port}", f"cannot serve there ({error.strerror or error})",
                        "give an address of this machine") from None
