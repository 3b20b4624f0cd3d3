"""The console's command (tools/console.py, retherm-console) as a process: usage errors exit 2 with the
reason, it prints the URL to open with its token, serves the page only with it, and stops cleanly (exit
0) on SIGTERM and on Ctrl-C. No engine: the console runs without one and says so."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import urllib.error
import urllib.request

import pytest
from conftest import REPO

CONSOLE = [sys.executable, str(REPO / "tools" / "console.py")]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--lcm-url", "udpm://239.255.76.67:7667?ttl=1"], "must set ttl=0"),
        (["--lcm-url", "udpm://224.0.0.1:7667?ttl=0"], "is not allowed"),
        (["--port", "70000"], "--port 70000 is not a TCP port: must be in [0, 65535]"),
        (["--port", "-1"], "--port -1 is not a TCP port"),
        (["--host", "192.168.1.5"], "--host 192.168.1.5 is not a loopback address"),
        (["--host", "::1"], "is not an IPv4 address"),
        (["--lost-after-s", "0"], "--lost-after-s 0.0 must be in [0.05, 60] s"),
    ],
)
def test_bad_usage_exits_2_with_the_reason(argv, message):
    r = subprocess.run(CONSOLE + argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert message in r.stderr


def test_launch_refuses_a_console_port_that_is_none():
    r = subprocess.run(
        [sys.executable, str(REPO / "tools" / "launch.py"), "--console", "--console-port", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--console-port 0 is not a TCP port" in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_it_prints_the_url_with_its_token_serves_with_it_only_and_stops_cleanly(lcm_url, sig):
    p = subprocess.Popen(
        CONSOLE + ["--lcm-url", lcm_url, "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline() == f"console: engine on {lcm_url}\n"
        line = p.stdout.readline()
        m = re.fullmatch(r"console: open (http://127\.0\.0\.1:(\d+))/\?token=([\w-]{43})\n", line)
        assert m, line
        base, token = m.group(1), m.group(3)
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base + "/api/state", timeout=10)
        assert e.value.code == 401
        e.value.close()
        req = urllib.request.Request(base + "/api/state", headers={"Authorization": f"Bearer {token}"})
        with urllib.request.urlopen(req, timeout=10) as r:
            state = json.loads(r.read())
        assert state["link"]["connected"] is False and state["link"]["reason"] == "no engine status heard yet"
        browser_like = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())
        with browser_like.open(f"{base}/?token={token}", timeout=10) as r:  # redirected, with the cookie
            assert r.status == 200 and r.url == base + "/" and b'id="abort"' in r.read()
    finally:
        p.send_signal(sig)
        out, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert out.endswith("console: stopped\n"), out + err
