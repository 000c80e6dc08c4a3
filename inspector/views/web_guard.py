"""Every viser page of the project is served through this guard: one listener, checked in-process.

viser has no authentication and no origin check: its websocket accepts any client that can reach
the port, including a page on another site opened in the reviewer's own browser (cross-site
websocket hijacking), and it moves to the next port when the asked one is taken. A token proxy
in front of it does not help on its own: viser still listens on a loopback TCP port that every
local user can reach. So :func:`serve_viser` runs viser on a socket this module binds itself and
checks every request inside the same process, in the handshake hook of the ``websockets`` server
viser is built on; there is no second, unguarded listener to walk around.

Checks, on every HTTP request and websocket upgrade:

- ``Host`` must name this server (DNS rebinding): on a loopback bind a loopback address or
  ``localhost`` with the served port; beyond loopback an IP literal, this machine's name, or,
  with a token, any name (the token's cookie is bound to the name the reviewer opened);
- a websocket upgrade must carry ``Origin`` equal to ``http(s)://<Host>``;
- with a token: ``GET ...?token=T`` with the right token sets an ``HttpOnly; SameSite=Strict``
  cookie (an HMAC of the token, never the token) and redirects to the same path without the
  query; any other request needs that cookie, else ``401`` and a page that asks for the token.
  Tokens are compared in constant time; the cookie parser skips malformed foreign cookies;
- every response carries ``X-Frame-Options: DENY``, ``Content-Security-Policy:
  frame-ancestors 'none'``, ``X-Content-Type-Options: nosniff``, ``Referrer-Policy:
  no-referrer`` and no ``Server`` header; a path over 2,048 characters gets ``414``, one the
  file system cannot look up ``404`` (never ``500``).

Each browser also gets a random id in an ``HttpOnly`` cookie (``hmd_browser``) on its first page
load; :meth:`ServedViser.browser_id` gives it for a connected client, so an app can remember
per-browser choices (the review page's reviewer name).

The pages also hide viser's "share" button (a public tunnel would carry the page past these
checks' intent; through the tunnel the ``Host`` check refuses it anyway).

The hook is installed by swapping, only while ``viser.ViserServer`` starts and under a lock,
the ``websockets`` module seen by ``viser.infra._infra``; the swap is undone before
:func:`serve_viser` returns, and a viser whose start does not go through it is refused (the
server is stopped), so an unguarded server is never left running.
"""

from __future__ import annotations

import contextvars
import hashlib
import hmac
import html
import http
import ipaddress
import logging
import re
import secrets
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

import viser
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from inspector.errors import InspectorError

from .net import bind_listening_socket, is_loopback

__all__ = ["GuardPolicy", "ServedViser", "parse_cookies", "serve_viser"]

log = logging.getLogger(__name__)

BROWSER_COOKIE = "hmd_browser"
MAX_PATH_CHARS = 2048
_BROWSER_ID = re.compile(r"^[A-Za-z0-9_-]{16,64}$")
SECURITY_HEADERS = {
    "X-Frame-Options": "DENY",
    "Content-Security-Policy": "frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
}

_PROMPT = """<!doctype html><html><head><meta charset="utf-8"><title>{title}</title>
</head><body style="font-family:sans-serif;margin:3em">
<h2>{title}: access token required</h2>{msg}
<form method="get" action="{action}"><input type="password" name="token" autofocus
placeholder="shared token" size="40"> <button type="submit">Open</button></form>
</body></html>"""


def parse_cookies(header: str) -> list[tuple[str, str]]:
    """``(name, value)`` pairs of a ``Cookie`` header, skipping pieces that are not ``a=b``.

    Tolerant by design: one malformed foreign cookie (``a="b; token=...``) must not hide the
    others, as it does with :class:`http.cookies.SimpleCookie`. Values keep their bytes
    (no unquoting); a name may repeat (cookies of other paths or ports of the same host).
    """
    out = []
    for piece in header.split(";"):
        name, eq, value = piece.partition("=")
        name = name.strip()
        if eq and name:
            out.append((name, value.strip()))
    return out


@dataclass(frozen=True)
class GuardPolicy:
    """Who may load the page and open its websocket.

    Attributes:
        host: the address the listener is bound to.
        port: the bound port.
        token: shared token required on every request, or None (loopback only).
        title: the page title shown by the token prompt.
    """

    host: str
    port: int
    token: str | None = None
    title: str = "hmd-inspector"

    @property
    def token_cookie(self) -> str:
        # Cookies are per host, not per port: two servers on one machine must not share one.
        return f"hmd_token_{self.port}"

    def _session_value(self) -> str:
        assert self.token is not None
        return hmac.new(self.token.encode(), b"hmd-inspector session", hashlib.sha256).hexdigest()

    def token_ok(self, candidate: str) -> bool:
        assert self.token is not None
        return hmac.compare_digest(candidate.encode(), self.token.encode())

    def host_ok(self, host_header: str | None) -> bool:
        """Whether a ``Host`` header names this server (see the module docstring)."""
        if not host_header:
            return False
        try:
            parts = urlsplit("//" + host_header)
            name, port = parts.hostname, parts.port
        except ValueError:
            return False
        if name is None or port != self.port:
            return False
        if is_loopback(self.host):
            return is_loopback(name)
        try:
            ipaddress.ip_address(name)
            return True  # an IP literal cannot be rebound
        except ValueError:
            pass
        if self.token is not None:
            return True  # the cookie is bound to the name the reviewer opened
        return name.lower() in _machine_names()

    def check(self, request: Request) -> Response | None:
        """The response refusing ``request``, a redirect setting the token cookie, or None."""
        if len(request.path) > MAX_PATH_CHARS:
            return _text(http.HTTPStatus.REQUEST_URI_TOO_LONG, "URI too long\n")
        headers = request.headers
        host = headers.get("Host")
        if not self.host_ok(host):
            return _text(http.HTTPStatus.FORBIDDEN, "unexpected Host header\n")
        upgrade = headers.get("Upgrade", "").lower() == "websocket"
        if upgrade:
            origin = headers.get("Origin")
            if origin not in (f"http://{host}", f"https://{host}"):
                log.warning("refused a websocket from origin %r (host %r)", origin, host)
                return _text(http.HTTPStatus.FORBIDDEN, "cross-origin websocket refused\n")
        if self.token is None:
            return None
        url = urlsplit(request.path)
        query = parse_qsl(url.query, keep_blank_values=True)
        given = [v for k, v in query if k == "token"]
        if given and not upgrade:
            if not self.token_ok(given[0]):
                return self._prompt("Wrong token.")
            rest = urlencode([(k, v) for k, v in query if k != "token"])
            cookie = (
                f"{self.token_cookie}={self._session_value()}; HttpOnly; SameSite=Strict; Path=/"
            )
            return _response(
                http.HTTPStatus.SEE_OTHER,
                {
                    "Location": (url.path or "/") + (f"?{rest}" if rest else ""),
                    "Set-Cookie": cookie,
                },
            )
        want = self._session_value()
        cookies = parse_cookies(headers.get("Cookie", ""))
        if any(n == self.token_cookie and hmac.compare_digest(v, want) for n, v in cookies):
            return None
        return self._prompt("")

    def _prompt(self, message: str) -> Response:
        msg = f"<p style='color:#b00'>{html.escape(message)}</p>" if message else ""
        body = _PROMPT.format(title=html.escape(self.title), msg=msg, action="/")
        return _response(
            http.HTTPStatus.UNAUTHORIZED,
            {"Content-Type": "text/html; charset=utf-8"},
            body.encode(),
        )


def browser_id_of(request: Request) -> str | None:
    """The browser id cookie of a request, or None (absent or malformed)."""
    for name, value in parse_cookies(request.headers.get("Cookie", "")):
        if name == BROWSER_COOKIE and _BROWSER_ID.match(value):
            return value
    return None


def _machine_names() -> frozenset[str]:
    names = {"localhost", socket.gethostname().lower()}
    try:
        names.add(socket.getfqdn().lower())
    except OSError:
        pass
    return frozenset(names)


def _response(status: http.HTTPStatus, headers: dict[str, str], body: bytes = b"") -> Response:
    h = Headers(headers)
    h["Content-Length"] = str(len(body))
    h["Cache-Control"] = "no-store"
    return Response(status.value, status.phrase, h, body)


def _text(status: http.HTTPStatus, text: str) -> Response:
    return _response(status, {"Content-Type": "text/plain; charset=utf-8"}, text.encode())


# ---- the server ----------------------------------------------------------------------------------

_START_LOCK = threading.Lock()
_REQUEST: contextvars.ContextVar[Request | None] = contextvars.ContextVar(
    "inspector_viser_request", default=None
)


class _Shim:
    """An attribute view of ``target`` with some attributes replaced."""

    def __init__(self, target: Any, **overrides: Any) -> None:
        self._target = target
        self._overrides = overrides

    def __getattr__(self, name: str) -> Any:
        if name in self._overrides:
            return self._overrides[name]
        return getattr(self._target, name)


class ServedViser:
    """A ``viser.ViserServer`` listening through the guard.

    Attributes:
        server: the viser server (build the page on it).
        policy: the checks applied to every request.
        host, port: where it listens (``port`` is the bound one, also when 0 was asked).
    """

    def __init__(self, server: viser.ViserServer, policy: GuardPolicy) -> None:
        self.server = server
        self.policy = policy
        self.host, self.port = policy.host, policy.port
        self._browsers: dict[int, str | None] = {}
        self._lock = threading.Lock()

        async def remember(client: viser.ClientHandle) -> None:
            # Runs on viser's event loop in the connection's task, where the handshake's request
            # is in the context (set by the guarded handler).
            request = _REQUEST.get()
            with self._lock:
                self._browsers[client.client_id] = (
                    None if request is None else browser_id_of(request)
                )

        def forget(client: viser.ClientHandle) -> None:
            with self._lock:
                self._browsers.pop(client.client_id, None)

        # Registered before the app's callbacks: viser awaits async connect callbacks in order
        # before it hands the sync ones to its thread pool.
        server.on_client_connect(remember)
        server.on_client_disconnect(forget)

    @property
    def url(self) -> str:
        """The page's address (a wildcard bind is shown as 127.0.0.1); never holds the token."""
        shown = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        if ":" in shown:
            shown = f"[{shown}]" if shown != "::" else "[::1]"
        return f"http://{shown}:{self.port}/"

    def browser_id(self, client: viser.ClientHandle) -> str | None:
        """The id of the browser a client connected from (its ``hmd_browser`` cookie), or None."""
        with self._lock:
            return self._browsers.get(client.client_id)

    def stop(self) -> None:
        self.server.stop()


def serve_viser(
    host: str,
    port: int,
    *,
    token: str | None = None,
    label: str | None = None,
    title: str = "hmd-inspector",
    port_flag: str = "--port",
) -> ServedViser:
    """Start a viser server on ``host:port`` behind the checks of :class:`GuardPolicy`.

    Args:
        host: address to bind (the callers default to 127.0.0.1).
        port: port to bind; 0 picks a free one. A taken port is an error, never another port.
        token: shared token every request must carry (cookie after ``?token=``), or None.
        label: viser's panel label.
        title: the token prompt's title.
        port_flag: the command-line flag named when the port is taken.

    Raises:
        InputError: the port cannot be bound (in use, not allowed), naming ``port_flag``.
        InspectorError: this viser cannot be served through the guard (it was stopped).
    """
    sock = bind_listening_socket(host, port, what=port_flag)
    policy = GuardPolicy(host=host, port=int(sock.getsockname()[1]), token=token, title=title)
    calls: list[bool] = []

    import viser.infra._infra as infra  # the module whose `websockets` name the shim replaces

    # The guard swaps a name viser does not export on purpose (the three ignores below).
    real = infra.websockets  # pyright: ignore[reportPrivateImportUsage]
    real_serve = real.asyncio.server.serve

    def guarded_serve(handler: Callable[..., Any], _host: Any, _port: Any, **kwargs: Any) -> Any:
        calls.append(True)
        viser_http = kwargs.pop("process_request", None)

        def process_request(connection: Any, request: Request) -> Response | None:
            refused = policy.check(request)
            if refused is not None:
                return refused
            if viser_http is None:
                return None
            try:
                return viser_http(connection, request)
            except OSError:  # e.g. a path segment over the file system's name limit
                return _text(http.HTTPStatus.NOT_FOUND, "NOT FOUND\n")

        def process_response(_connection: Any, request: Request, response: Response) -> None:
            for k, v in SECURITY_HEADERS.items():
                response.headers[k] = v
            path = urlsplit(request.path).path
            if (
                response.status_code == 200
                and path in ("/", "/index.html")
                and browser_id_of(request) is None
            ):
                response.headers["Set-Cookie"] = (
                    f"{BROWSER_COOKIE}={secrets.token_urlsafe(18)}; HttpOnly; SameSite=Strict;"
                    " Path=/; Max-Age=31536000"
                )

        async def guarded_handler(connection: Any) -> None:
            _REQUEST.set(connection.request)
            await handler(connection)

        kwargs.pop("server_header", None)
        return real_serve(
            guarded_handler,
            sock=sock,
            process_request=process_request,
            process_response=process_response,
            server_header=None,
            **kwargs,
        )

    shim = _Shim(
        real,
        asyncio=_Shim(real.asyncio, server=_Shim(real.asyncio.server, serve=guarded_serve)),
    )
    with _START_LOCK:
        infra.websockets = shim  # pyright: ignore[reportPrivateImportUsage]
        try:
            # If the swap did not take (another viser), viser would bind this loopback port,
            # which the socket above holds, and move on: the check below stops it at once.
            server = viser.ViserServer(
                host="127.0.0.1", port=policy.port, label=label, verbose=False
            )
        except BaseException:
            sock.close()
            raise
        finally:
            infra.websockets = real  # pyright: ignore[reportPrivateImportUsage]
    if not calls:
        server.stop()
        sock.close()
        raise InspectorError(
            f"viser {viser.__version__} started without the request checks of "
            "inspector.views.web_guard; refusing to serve an unguarded page (install viser 1.1)"
        )
    return ServedViser(server, policy)
