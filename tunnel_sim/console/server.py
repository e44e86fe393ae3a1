"""The console's web server: the page, a server-sent-event stream of the rig's snapshot, and the command endpoint.

Security (a page that can stop a wind tunnel):

- it binds to 127.0.0.1 by default; any other address needs TLS (``ssl_context``) AND a login (HTTP basic
  authentication over that TLS, ``credentials``), or :class:`ConsoleServer` refuses to start;
- every request's ``Host`` must name this server (a DNS-rebinding page cannot reach it under another name);
- commands (``POST /api/command``) need the per-start random token that the page carries (a 256-bit
  ``secrets.token_urlsafe``), in the ``X-Console-Token`` header, and a JSON body; a request whose ``Origin``
  is not this server's is refused (403) before anything else, as is the stream without the token;
- a command while no node holds the rig's liveliness token is refused at once (409), never queued: the node
  being gone is said in the reply and on the page;
- responses carry a strict Content-Security-Policy (scripts from this server only), ``X-Frame-Options: DENY``,
  ``nosniff`` and ``no-store``.
"""

from __future__ import annotations

import base64
import hmac
import json
import secrets
import ssl
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlsplit

from daq.wire import strict_json
from daq.wire.session import is_loopback_endpoint
from tunnel_sim.client import NoReply, Refused, Tunnel, TunnelError
from tunnel_sim.console.live import RigFeed

__all__ = [
    "ConsoleServer",
    "ConsoleSecurityError",
    "MAX_BODY_BYTES",
    "STREAM_INTERVAL_S",
    "is_loopback_host",
]

MAX_BODY_BYTES = 4096
"""Largest command request body, bytes."""

STREAM_INTERVAL_S = 0.2
"""Wall time between two snapshots on the event stream, s."""

_SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; "
                               "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}

_STATIC = {"/": ("console.html", "text/html; charset=utf-8"),
           "/console.js": ("console.js", "text/javascript; charset=utf-8"),
           "/console.css": ("console.css", "text/css; charset=utf-8")}


class ConsoleSecurityError(ValueError):
    """The console was asked to listen beyond loopback without TLS and a login."""


def is_loopback_host(host: str) -> bool:
    return is_loopback_endpoint(f"tcp/{host}:1")


class ConsoleServer:
    """Serve the console of one rig.

    Parameters
    ----------
    feed : RigFeed
        The rig's live view (started by the caller).
    tunnel : Tunnel
        The command client (the same commands as ``tunnel-sim cmd``).
    host : str
        Address to bind (default loopback).
    port : int
        Port (0: any free port; see :attr:`port`).
    ssl_context : ssl.SSLContext, optional
        TLS; required off loopback.
    credentials : dict, optional
        ``{user: password}`` for HTTP basic authentication; required off loopback.
    """

    def __init__(self, feed: RigFeed, tunnel: Tunnel, host: str = "127.0.0.1", port: int = 0,
                 ssl_context: ssl.SSLContext | None = None, credentials: dict[str, str] | None = None) -> None:
        self.loopback = is_loopback_host(host)
        if not self.loopback and (ssl_context is None or not credentials):
            raise ConsoleSecurityError(f"refusing to listen on {host}: off this host the console needs TLS and a "
                                       "login (give --tls-cert, --tls-key and --login FILE)")
        self.feed, self.tunnel, self.credentials = feed, tunnel, dict(credentials or {})
        self.token = secrets.token_urlsafe(32)
        self.scheme = "https" if ssl_context is not None else "http"
        self.stopping = threading.Event()
        handler = type("Handler", (_Handler,), {"console": self})
        self.httpd = ThreadingHTTPServer((host, port), handler)
        self.httpd.daemon_threads = True
        if ssl_context is not None:
            self.httpd.socket = ssl_context.wrap_socket(self.httpd.socket, server_side=True)
        self.host, self.port = host, int(self.httpd.server_address[1])
        names = {host} | ({"127.0.0.1", "localhost", "[::1]"} if self.loopback else set())
        self.allowed_hosts = {f"{n}:{self.port}" for n in names}
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The page's address."""
        return f"{self.scheme}://{self.host}:{self.port}/"

    def origin_ok(self, origin: str | None, host_header: str) -> bool:
        """No Origin (not a browser's cross-site request), or exactly this server's origin."""
        return origin is None or origin == f"{self.scheme}://{host_header}"

    def start(self) -> None:
        """Serve on a thread."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="console-http", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop serving (open streams end within one stream interval)."""
        self.stopping.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        if self._thread is not None:
            self._thread.join(5)

    # ---------------------------------------------------------------------------------- commands
    def command(self, body: Any) -> tuple[int, dict[str, Any]]:
        """Apply a decoded command request ``{"action": ..., "params": {...}}``; (HTTP status, JSON reply)."""
        if not isinstance(body, dict) or not isinstance(body.get("action"), str):
            return 400, {"ok": False, "error": 'malformed: the request must be {"action": "...", "params": {...}}'}
        params = body.get("params", {})
        extra = set(body) - {"action", "params"}
        if not isinstance(params, dict) or extra:
            return 400, {"ok": False, "error": "malformed: only action and params (an object) may be given"}
        if not self.feed.node_alive():
            return 409, {"ok": False, "error": f"refused by the console: the node of rig {self.feed.rig!r} is gone "
                                               f"(no liveliness token vwt/{self.feed.rig}/alive/*); the command was "
                                               "not sent", "node_gone": True}
        try:
            state = self.tunnel.command(body["action"], **params)
        except Refused as exc:
            return 200, {"ok": False, "error": exc.error, "interlock": exc.interlock}
        except NoReply as exc:
            return 504, {"ok": False, "error": str(exc)}
        except TunnelError as exc:
            return 502, {"ok": False, "error": str(exc)}
        except TypeError as exc:  # a parameter name that is not an identifier
            return 400, {"ok": False, "error": f"invalid: {exc}"}
        return 200, {"ok": True, "summary": f"accepted {body['action']}: {state.summary()}",
                     "state": {k: v for k, v in state.__dict__.items() if k != "extra"}}


class _Handler(BaseHTTPRequestHandler):
    console: ConsoleServer
    server_version = "tunnel-sim-console"
    sys_version = ""
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base class's name)
        pass  # quiet: the terminal shows the start line and errors only

    # ------------------------------------------------------------------------------ plumbing
    def _send(self, status: int, body: bytes, content_type: str, extra: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for k, v in {**_SECURITY_HEADERS, **(extra or {})}.items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status: int, obj: dict[str, Any], extra: dict[str, str] | None = None) -> None:
        self._send(status, strict_json.dumps(obj).encode(), "application/json", extra)

    def _gate(self) -> bool:
        """Host, login and Origin checks common to every request; False when an error was sent."""
        c = self.console
        host = self.headers.get("Host", "")
        if host not in c.allowed_hosts:
            self._json(421, {"ok": False, "error": f"refused by the console: Host {host[:80]!r} is not this server"})
            return False
        if c.credentials and not self._logged_in():
            self._json(401, {"ok": False, "error": "login required"}, {"WWW-Authenticate": 'Basic realm="tunnel console"'})
            return False
        if not c.origin_ok(self.headers.get("Origin"), host):
            self._json(403, {"ok": False, "error": f"refused by the console: cross-origin request (Origin "
                                                   f"{self.headers.get('Origin', '')[:80]!r})"})
            return False
        return True

    def _logged_in(self) -> bool:
        auth = self.headers.get("Authorization", "")
        if not auth.startswith("Basic "):
            return False
        try:
            user, _, password = base64.b64decode(auth[6:], validate=True).decode("utf-8").partition(":")
        except (ValueError, UnicodeDecodeError):
            return False
        expected = self.console.credentials.get(user)
        return expected is not None and hmac.compare_digest(expected.encode(), password.encode())

    def _token_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given.encode(), self.console.token.encode())

    # ------------------------------------------------------------------------------ GET
    def do_GET(self) -> None:  # noqa: N802 (the base class's name)
        if not self._gate():
            return
        url = urlsplit(self.path)
        if url.path == "/favicon.ico":  # no icon: say so without an error in the browser's console
            self._send(204, b"", "image/x-icon")
            return
        if url.path in _STATIC:
            name, ctype = _STATIC[url.path]
            text = resources.files("tunnel_sim.console").joinpath("static", name).read_text("utf-8")
            if name == "console.html":
                text = text.replace("{{TOKEN}}", self.console.token).replace("{{RIG}}", self.console.feed.rig)
            self._send(200, text.encode("utf-8"), ctype)
            return
        token = parse_qs(url.query).get("token", [None])[0]
        if url.path in ("/api/stream", "/api/snapshot") and not self._token_ok(token):
            self._json(403, {"ok": False, "error": "refused by the console: missing or wrong console token"})
            return
        if url.path == "/api/snapshot":
            self._json(200, self.console.feed.snapshot())
            return
        if url.path == "/api/stream":
            self._stream()
            return
        self._json(404, {"ok": False, "error": f"no such page {url.path[:80]!r}"})

    def _stream(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        for k, v in _SECURITY_HEADERS.items():
            self.send_header(k, v)
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        c = self.console
        try:
            while not c.stopping.is_set():
                data = strict_json.dumps(c.feed.snapshot())
                self.wfile.write(f"data: {data}\n\n".encode())
                self.wfile.flush()
                time.sleep(STREAM_INTERVAL_S)
        except (BrokenPipeError, ConnectionResetError, ssl.SSLError, OSError):
            pass  # the page went away

    # ------------------------------------------------------------------------------ POST
    def do_POST(self) -> None:  # noqa: N802
        if not self._gate():
            return
        if urlsplit(self.path).path != "/api/command":
            self._json(404, {"ok": False, "error": "no such endpoint"})
            return
        if not self._token_ok(self.headers.get("X-Console-Token")):
            self._json(403, {"ok": False, "error": "refused by the console: missing or wrong console token "
                                                   "(X-Console-Token)"})
            return
        if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
            self._json(415, {"ok": False, "error": "malformed: the command must be sent as application/json"})
            return
        try:
            length = int(self.headers.get("Content-Length", ""))
        except ValueError:
            self._json(411, {"ok": False, "error": "malformed: Content-Length required"})
            return
        if not 0 < length <= MAX_BODY_BYTES:
            self._json(413, {"ok": False, "error": f"malformed: a command body is 1 to {MAX_BODY_BYTES} bytes"})
            return
        try:
            body = json.loads(self.rfile.read(length).decode("utf-8"),
                              parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"non-finite {c}")))
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            self._json(400, {"ok": False, "error": f"malformed: the body is not JSON ({str(exc)[:80]})"})
            return
        status, reply = self.console.command(body)
        self._json(status, reply)
