"""The console's web application (Starlette): one page, its script and style,
a small JSON API and a WebSocket that pushes the engine live.

Routes (every one behind the access token, retherm.console.access):

- ``GET /``: the page; ``GET /static/...``: its script and style (package data);
- ``GET /api/state``: everything the page is first sent (the ``snapshot`` message);
- ``POST /api/shot`` ``{"aim_c", "duration_ms", "max_irradiation_ms", "dose_target"}``: 202 and
  the shot's id, the engine's answer (its result, or its rejection and reason)
  following on the WebSocket; 422 with the reason when the console refuses the
  request (retherm.console.requests), 503 while the engine is lost;
- ``POST /api/abort``: sent at once, whatever the console believes of the engine;
- ``POST /api/reset`` ``{"confirm": true}``: clears a latched fault;
- ``GET /api/shots``; ``GET /api/shots/<id>.csv``: a shot's trace as
  ``tools/shot.py --out`` writes it (``tools/identify.py`` reads it);
- ``WS /ws``: a ``snapshot``, then every ``status``, ``link``, ``telemetry``,
  ``result`` and ``progress`` message (retherm.console.state).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from retherm.console.access import TokenGate
from retherm.console.bridge import LcmBridge
from retherm.console.hub import DROPPED, Hub, encode
from retherm.console.requests import RequestError, parse_reset_request, parse_shot_request
from retherm.console.state import ConsoleState

#: hosts the console answers to by default (the Host header; DNS rebinding)
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")
#: how often the link to the engine is judged, s
LINK_CHECK_S = 0.05
#: how often the pages are told the link's state even when nothing changed, s (their own watchdog)
HEARTBEAT_S = 0.25
#: the page's security headers: nothing but this console's own script, style and socket
PAGE_HEADERS = {
    "content-security-policy": (
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self';"
        " base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    ),
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
    "cache-control": "no-store",
}


class PageFiles(StaticFiles):
    """The page's files (package data) with the page's security headers on every one,
    index.html reached under /static/ included."""

    def file_response(self, *args, **kwargs) -> Response:
        response = super().file_response(*args, **kwargs)
        response.headers.update(PAGE_HEADERS)
        return response


class Console:
    """The running console: the bridge to the engine, what it knows, the pages."""

    def __init__(self, bridge: LcmBridge, state: ConsoleState, hub: Hub):
        self.bridge = bridge
        self.state = state
        self.hub = hub
        self._last_shot_id = 0

    def on_event(self, event) -> None:
        """A bridge event (in the event loop)."""
        for m in self.state.handle(event, time.monotonic()):
            self.hub.broadcast(m)

    async def watch_link(self) -> None:
        """Declares the engine lost when its status stops; tells the pages the link's state."""
        next_beat = 0.0
        while True:
            await asyncio.sleep(LINK_CHECK_S)
            now = time.monotonic()
            changed = self.state.check_link(now)
            for m in changed:
                self.hub.broadcast(m)
            if not changed and now >= next_beat:
                self.hub.broadcast(self.state.link_message(now))
            if changed or now >= next_beat:
                next_beat = now + HEARTBEAT_S

    def next_shot_id(self) -> int:
        """A fresh shot id (> 0): from the clock in ms, always increasing."""
        self._last_shot_id = max(self._last_shot_id + 1, int(time.time() * 1e3) % (1 << 40) + 1)
        return self._last_shot_id


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers={"cache-control": "no-store"})


async def _json_body(request: Request):
    if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
        raise RequestError("the body must be JSON (Content-Type: application/json)")
    try:
        return json.loads(await request.body())
    except ValueError as e:
        raise RequestError(f"the body is not valid JSON: {e}") from e


class _Routes:
    """The console's HTTP and WebSocket endpoints on one `console` (each a method, each one request)."""

    def __init__(self, console: Console, lost_after_s: float):
        self.console = console
        self.bridge = console.bridge
        self.lost_after_s = lost_after_s

    def lost(self) -> JSONResponse | None:
        """The refusal of a command that needs the engine, when it is not connected (None when it is)."""
        if self.console.state.link.connected:
            return None
        why = self.console.state.link.as_json(time.monotonic(), self.lost_after_s)["reason"]
        return _error(503, f"the engine is not connected ({why}): nothing was sent")

    async def page(self, _request: Request) -> Response:
        from importlib.resources import files

        html = (files("retherm.console") / "static" / "index.html").read_bytes()
        return Response(html, media_type="text/html; charset=utf-8", headers=PAGE_HEADERS)

    async def api_state(self, _request: Request) -> Response:
        return Response(encode(self.console.state.snapshot(time.monotonic())), media_type="application/json")

    async def api_shot(self, request: Request) -> Response:
        try:
            form = parse_shot_request(await _json_body(request))
        except RequestError as e:
            return _error(422, str(e))
        refused = self.lost()
        if refused:
            return refused
        shot_id = self.console.next_shot_id()
        self.bridge.request_shot(form, shot_id)
        return JSONResponse({"shot_id": shot_id, "sent": "shot"}, status_code=202)

    async def api_abort(self, _request: Request) -> Response:
        self.bridge.abort()  # always: ABORT is never held back by what the console believes
        body = {"sent": "abort"}
        if not self.console.state.link.connected:
            body["warning"] = "the engine is not connected: ABORT sent anyway"
        return JSONResponse(body, status_code=202)

    async def api_reset(self, request: Request) -> Response:
        try:
            parse_reset_request(await _json_body(request))
        except RequestError as e:
            return _error(422, str(e))
        refused = self.lost()
        if refused:
            return refused
        self.bridge.reset()
        return JSONResponse({"sent": "reset"}, status_code=202)

    async def api_shots(self, _request: Request) -> Response:
        rows = [r.as_json() for r in self.console.state.shots.rows()]
        return Response(encode({"shots": rows}), media_type="application/json")

    async def api_shot_csv(self, request: Request) -> Response:
        shot_id = request.path_params["shot_id"]
        row = self.console.state.shots.get(shot_id)
        if row is None or not row.rows:
            return _error(404, f"no trace of shot {shot_id} in this console's table")
        return Response(
            row.csv_text(),
            media_type="text/csv",
            headers={"content-disposition": f'attachment; filename="shot_{shot_id}.csv"', "cache-control": "no-store"},
        )

    async def ws_endpoint(self, ws: WebSocket) -> None:
        await ws.accept()
        q = self.console.hub.join()
        try:
            first = encode(self.console.state.snapshot(time.monotonic()))  # before any await: nothing is missed
            await ws.send_text(first)
            pump = asyncio.create_task(_pump(ws, q))
            drain = asyncio.create_task(_drain(ws))
            _done, pending = await asyncio.wait({pump, drain}, return_when=asyncio.FIRST_COMPLETED)
            for t in pending:
                t.cancel()
        except WebSocketDisconnect:
            pass
        finally:
            self.console.hub.leave(q)

    def table(self) -> list:
        return [
            Route("/", self.page),
            Route("/api/state", self.api_state),
            Route("/api/shot", self.api_shot, methods=["POST"]),
            Route("/api/abort", self.api_abort, methods=["POST"]),
            Route("/api/reset", self.api_reset, methods=["POST"]),
            Route("/api/shots", self.api_shots),
            Route("/api/shots/{shot_id:int}.csv", self.api_shot_csv),
            WebSocketRoute("/ws", self.ws_endpoint),
            Mount("/static", PageFiles(packages=[("retherm.console", "static")]), name="static"),
        ]


def create_app(
    bridge: LcmBridge,
    token: str,
    lost_after_s: float = 0.5,
    allowed_hosts: tuple[str, ...] = LOOPBACK_HOSTS,
) -> Starlette:
    """The console's application on `bridge` (started and stopped with the app's lifespan).

    Parameters
    ----------
    bridge : LcmBridge
        The transport to the engine (not started yet).
    token : str
        The access token every request must carry.
    lost_after_s : float
        The engine counts as lost after this long without a status.
    allowed_hosts : tuple of str
        Host headers answered (TrustedHostMiddleware).
    """
    console = Console(bridge, ConsoleState(lost_after_s), Hub())

    @contextlib.asynccontextmanager
    async def lifespan(_app):
        loop = asyncio.get_running_loop()
        bridge.start(lambda event: loop.call_soon_threadsafe(console.on_event, event))
        watcher = asyncio.create_task(console.watch_link())
        try:
            yield
        finally:
            watcher.cancel()
            bridge.stop()

    app = Starlette(
        routes=_Routes(console, lost_after_s).table(),
        middleware=[
            Middleware(TrustedHostMiddleware, allowed_hosts=list(allowed_hosts)),
            Middleware(TokenGate, token=token),
        ],
        lifespan=lifespan,
    )
    app.state.console = console
    return app


async def _pump(ws: WebSocket, q: asyncio.Queue) -> None:
    while True:
        text = await q.get()
        if text is DROPPED:
            await ws.close(code=1013, reason="the page fell behind; reconnect")  # 1013: try again later
            return
        await ws.send_text(text)


async def _drain(ws: WebSocket) -> None:
    """The page sends nothing the console acts on; this only notices it leave."""
    while True:
        msg = await ws.receive()
        if msg["type"] == "websocket.disconnect":
            return
