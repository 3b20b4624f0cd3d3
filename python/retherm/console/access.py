"""Who may use the console: the holder of its access token, from this host.

The console commands a treatment laser, so every request needs the token:
the page, its script and style, the WebSocket and every API call. The token
(``secrets.token_urlsafe``, 256 bits) is printed at start inside the URL to
open, as notebook servers do; it is compared in constant time
(``hmac.compare_digest``). It is accepted from

- the query (``?token=...``): the page (``/``) answers with a cookie and a
  redirect to itself without it, so the token leaves the address bar;
- that cookie (``HttpOnly``, ``SameSite=Strict``: a page of another site
  cannot make the browser send it);
- an ``Authorization: Bearer ...`` header (tools, tests).

Refusals: 401 without a token, 403 with a wrong one (for a WebSocket: the
handshake is refused, close code 1008 before accept). A request carrying an
``Origin`` of another site (a cross-site form or script, a WebSocket opened
from another page) is refused with 403 whatever its token; the Host header is
checked by Starlette's TrustedHostMiddleware (against DNS rebinding).
"""

from __future__ import annotations

import hmac
import secrets
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlencode

COOKIE = "retherm_console_token"
QUERY = "token"
WS_POLICY_VIOLATION = 1008  # RFC 6455: the endpoint received a message that violates its policy


def new_token() -> str:
    """A fresh random access token (URL-safe, 43 characters)."""
    return secrets.token_urlsafe(32)


def _header(scope, name: bytes) -> str | None:
    for k, v in scope.get("headers", []):
        if k == name:
            return v.decode("latin-1")
    return None


def presented_token(scope) -> tuple[str | None, str]:
    """The token a request carries and where: ("...", "query" | "cookie" | "header"), or (None, "")."""
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    if query.get(QUERY):
        return query[QUERY][0], "query"
    auth = _header(scope, b"authorization")
    if auth and auth.lower().startswith("bearer "):
        return auth[7:].strip(), "header"
    cookie = _header(scope, b"cookie")
    if cookie:
        jar = SimpleCookie()
        try:
            jar.load(cookie)
        except Exception:  # noqa: BLE001 - a malformed cookie header is no token
            return None, ""
        if COOKIE in jar:
            return jar[COOKIE].value, "cookie"
    return None, ""


def same_origin(scope) -> bool:
    """No Origin header (not a browser's cross-site request), or one naming this host."""
    origin = _header(scope, b"origin")
    if origin is None:
        return True
    host = _header(scope, b"host")
    scheme = "https" if scope.get("scheme") in ("https", "wss") else "http"
    return host is not None and hmac.compare_digest(origin.encode(), f"{scheme}://{host}".encode())


class TokenGate:
    """ASGI middleware: every HTTP request and WebSocket needs `token` (see the module)."""

    def __init__(self, app, token: str):
        if len(token) < 16:
            raise ValueError("the access token must have at least 16 characters")
        self.app = app
        self._token = token.encode()

    def _verdict(self, scope) -> tuple[int, str, str]:
        """(0 | 401 | 403, reason, where the token came from)."""
        if not same_origin(scope):
            return 403, "cross-origin request refused", ""
        token, where = presented_token(scope)
        if token is None:
            return 401, "access token required: open the URL the console printed at start", ""
        if not hmac.compare_digest(token.encode(), self._token):
            return 403, "wrong access token", where
        return 0, "", where

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        code, reason, where = self._verdict(scope)
        if scope["type"] == "websocket":
            if code:
                await receive()  # websocket.connect
                await send({"type": "websocket.close", "code": WS_POLICY_VIOLATION, "reason": reason})
                return
            await self.app(scope, receive, send)
            return
        if code:
            await _plain(send, code, reason)
            return
        if where == "query" and scope.get("method") == "GET" and scope.get("path") == "/":
            await self._to_cookie(scope, send)
            return
        await self.app(scope, receive, send)

    async def _to_cookie(self, scope, send) -> None:
        """The same URL without the token, and the cookie that carries it from now on."""
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        query.pop(QUERY, None)
        location = scope.get("path", "/") + (("?" + urlencode(query, doseq=True)) if query else "")
        cookie = f"{COOKIE}={self._token.decode()}; Path=/; HttpOnly; SameSite=Strict"
        await send(
            {
                "type": "http.response.start",
                "status": 303,
                "headers": [
                    (b"location", location.encode("latin-1")),
                    (b"set-cookie", cookie.encode("latin-1")),
                    (b"cache-control", b"no-store"),
                    (b"content-length", b"0"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": b""})


async def _plain(send, status: int, text: str) -> None:
    body = f"{status} {text}\n".encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"text/plain; charset=utf-8"),
                (b"content-length", str(len(body)).encode()),
                (b"cache-control", b"no-store"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
