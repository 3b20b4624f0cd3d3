"""The console's web server without a browser (Starlette's TestClient): the access token on every
route and on the WebSocket, cross-site requests, the Host header, the checks of the shot form and
their messages, and what it does while no engine answers. The bridge is the real one, on a
test-only LCM URL (udpm, ttl=0) where no engine runs."""

from __future__ import annotations

import re

import pytest
from retherm.console.access import COOKIE, WS_POLICY_VIOLATION, new_token
from retherm.console.app import LOOPBACK_HOSTS, create_app
from retherm.console.bridge import LcmBridge
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

BASE = "http://127.0.0.1:8765"
ROUTES = [
    ("GET", "/"),
    ("GET", "/static/console.js"),
    ("GET", "/static/console.css"),
    ("GET", "/static/index.html"),
    ("GET", "/api/state"),
    ("GET", "/api/shots"),
    ("GET", "/api/shots/1.csv"),
    ("POST", "/api/shot"),
    ("POST", "/api/abort"),
    ("POST", "/api/reset"),
]


@pytest.fixture()
def token() -> str:
    return new_token()


@pytest.fixture()
def client(lcm_url, token):
    # TestClient's WebSockets say Host: testserver, whatever the base URL
    app = create_app(LcmBridge(lcm_url), token, allowed_hosts=(*LOOPBACK_HOSTS, "testserver"))
    with TestClient(app, base_url=BASE, follow_redirects=False) as c:
        yield c


def bearer(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


def test_a_token_is_fresh_and_long():
    a, b = new_token(), new_token()
    assert a != b and len(a) >= 43 and re.fullmatch(r"[A-Za-z0-9_-]+", a)


@pytest.mark.parametrize(("method", "path"), ROUTES)
def test_every_route_refuses_without_the_token_and_with_a_wrong_one(client, method, path):
    r = client.request(method, path, json={"aim_c": 40} if method == "POST" else None)
    assert r.status_code == 401, r.text
    assert "access token required" in r.text
    wrong = new_token()
    for kw in ({"headers": bearer(wrong)}, {"params": {"token": wrong}}, {"cookie": wrong}):
        client.cookies.clear()
        if "cookie" in kw:
            client.cookies.set(COOKIE, kw.pop("cookie"))
        r = client.request(method, path, **kw)
        assert r.status_code == 403, (kw, r.text)
        assert "wrong access token" in r.text


def test_the_websocket_refuses_without_the_token_and_with_a_wrong_one(client, token):
    for headers in ({}, bearer(new_token()), {"Cookie": f"{COOKIE}={new_token()}"}):
        with pytest.raises(WebSocketDisconnect) as e, client.websocket_connect("/ws", headers=headers):
            pass
        assert e.value.code == WS_POLICY_VIOLATION
    with client.websocket_connect("/ws", headers=bearer(token)) as ws:
        first = ws.receive_json()
    assert first["type"] == "snapshot"


def test_the_token_in_the_url_becomes_a_strict_cookie_and_leaves_the_address(client, token):
    r = client.get("/", params={"token": token})
    assert r.status_code == 303 and r.headers["location"] == "/"
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"{COOKIE}={token};") and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    page = client.get("/")  # the client keeps the cookie, as a browser does
    assert page.status_code == 200 and 'id="abort"' in page.text
    csp = page.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "connect-src 'self'" in csp and "frame-ancestors 'none'" in csp
    assert client.get("/static/console.js").status_code == 200
    for path in ("/static/index.html", "/static/console.js", "/static/console.css"):  # the same headers on each
        r = client.get(path)
        assert r.status_code == 200 and r.headers["content-security-policy"] == csp, path
        assert r.headers["x-content-type-options"] == "nosniff"
    # the cookie opens the WebSocket too (given by hand: TestClient's WebSockets are on another host)
    with client.websocket_connect("/ws", headers={"Cookie": f"{COOKIE}={token}"}) as ws:
        assert ws.receive_json()["type"] == "snapshot"


def test_a_cross_site_request_is_refused_whatever_its_token(client, token):
    evil = {**bearer(token), "Origin": "http://evil.example"}
    assert client.post("/api/abort", headers=evil).status_code == 403
    assert client.get("/api/state", headers=evil).status_code == 403
    with pytest.raises(WebSocketDisconnect) as e, client.websocket_connect("/ws", headers=evil):
        pass
    assert e.value.code == WS_POLICY_VIOLATION
    same = {**bearer(token), "Origin": BASE}
    assert client.post("/api/abort", headers=same).status_code == 202


def test_a_foreign_host_header_is_refused(client, token):
    r = client.get("/api/state", headers={**bearer(token), "Host": "rebound.example:8765"})
    assert r.status_code == 400


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({}, "aim_c is required: a number in (0, 100) degC"),
        ({"aim_c": "40"}, "aim_c = '40' is not a number"),
        ({"aim_c": True}, "aim_c = True is not a number"),
        ({"aim_c": 150}, "aim_c = 150 is out of range: must be in (0, 100) degC"),
        ({"aim_c": 0}, "aim_c = 0 is out of range"),
        ({"aim_c": 40, "duration_ms": 0.5}, "duration_ms = 0.5 is out of range: must be in [1, 60000] ms"),
        ({"aim_c": 40, "max_irradiation_ms": -1}, "max_irradiation_ms = -1 is out of range: must be in [0, 60000] ms"),
        ({"aim_c": 40, "power_mw": 50}, "unknown field 'power_mw' in the shot request"),
        ({"aim_c": 40, "dose_target": -0.5}, "dose_target = -0.5 is out of range: must be in [0, 1e+06] Omega"),
        ({"aim_c": 40, "dose_target": "1"}, "dose_target = '1' is not a number"),
        ([40], "a shot request is a JSON object of aim_c, duration_ms, max_irradiation_ms, dose_target"),
    ],
)
def test_the_shot_form_is_checked_with_messages_that_name_the_field_and_range(client, token, body, message):
    r = client.post("/api/shot", json=body, headers=bearer(token))
    assert r.status_code == 422
    assert message in r.json()["error"]


def test_non_finite_and_non_json_bodies_are_refused(client, token):
    h = {**bearer(token), "Content-Type": "application/json"}
    for raw, message in (
        (b'{"aim_c": NaN}', "aim_c = nan is out of range"),
        (b'{"aim_c": Infinity}', "aim_c = inf is out of range"),
        (b'{"aim_c": 4', "the body is not valid JSON"),
    ):
        r = client.post("/api/shot", content=raw, headers=h)
        assert r.status_code == 422 and message in r.json()["error"], r.text
    r = client.post("/api/shot", content=b"aim_c=40", headers={**bearer(token), "Content-Type": "text/plain"})
    assert r.status_code == 422 and "Content-Type: application/json" in r.json()["error"]


def test_reset_needs_a_confirmation(client, token):
    r = client.post("/api/reset", json={}, headers=bearer(token))
    assert r.status_code == 422 and '{"confirm": true}' in r.json()["error"]
    r = client.post("/api/reset", json={"confirm": "yes"}, headers=bearer(token))
    assert r.status_code == 422


def test_without_an_engine_nothing_is_sent_but_abort_and_the_page_is_told(client, token):
    state = client.get("/api/state", headers=bearer(token)).json()
    assert state["link"] == {"connected": False, "status_age_s": None, "reason": "no engine status heard yet"}
    assert state["status"] is None and state["shots"] == [] and state["live"] is None
    assert [f["name"] for f in state["fields"]] == ["aim_c", "duration_ms", "max_irradiation_ms", "dose_target"]
    r = client.post("/api/shot", json={"aim_c": 40}, headers=bearer(token))
    assert r.status_code == 503 and "the engine is not connected (no engine status heard yet)" in r.json()["error"]
    r = client.post("/api/reset", json={"confirm": True}, headers=bearer(token))
    assert r.status_code == 503
    r = client.post("/api/abort", headers=bearer(token))  # ABORT is never held back
    assert r.status_code == 202 and "ABORT sent anyway" in r.json()["warning"]
    r = client.get("/api/shots/123.csv", headers=bearer(token))
    assert r.status_code == 404 and "no trace of shot 123" in r.json()["error"]
    with client.websocket_connect("/ws", headers=bearer(token)) as ws:
        assert ws.receive_json()["link"]["connected"] is False
        beat = ws.receive_json()  # the heartbeat: the page knows the console is alive and the engine is not
    assert beat["type"] == "link" and beat["link"]["connected"] is False
