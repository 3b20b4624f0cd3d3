"""The operator console: the engine live in a web page.

Serves one page on http://127.0.0.1:PORT/ that shows the engine's state and
health, draws the running shot's temperature and power as it happens (the
engine's 1 kHz telemetry), fires shots, ABORTs and RESETs, and lists the
shots since it started, each downloadable as CSV (the format tools/identify.py
reads). The engine (retherm-engine, e.g. started by tools/launch.py) must run
on the same LCM URL; `tools/launch.py --console` starts all three (after
its host check: `--allow-unfit-host` on a host unfit to treat, e.g. a VM).

The page needs the access token printed at start: open the URL it prints
(http://127.0.0.1:PORT/?token=...). The console listens on the loopback
interface only unless --allow-remote is given (see docs/console.md: the token
is then the only protection, over plain HTTP).

Exit status: 0 after Ctrl-C/SIGTERM, 1 if it could not listen or failed,
2 on bad usage (a bad URL, port or host).
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import signal
import socket
import sys

from retherm.transport import DEFAULT_LCM_URL, check_lcm_url

DEFAULT_PORT = 8765
#: a token chosen by the parent process (tools/launch.py --console), else a fresh one
TOKEN_ENV = "RETHERM_CONSOLE_TOKEN"


def is_loopback(host: str) -> bool:
    """127.0.0.0/8 or 'localhost'."""
    if host == "localhost":
        return True
    try:
        return ipaddress.IPv4Address(host).is_loopback
    except ValueError:
        return False


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help=f"the engine's LCM URL (default {DEFAULT_LCM_URL})")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0: any free)")
    ap.add_argument("--host", default="127.0.0.1", help="IPv4 address to listen on (default 127.0.0.1)")
    ap.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a --host that is not loopback: anyone who can reach it and has the token commands the laser",
    )
    ap.add_argument(
        "--lost-after-s",
        type=float,
        default=0.5,
        help="show ENGINE LOST after this long without an engine status (default 0.5; must exceed the engine's"
        " status period, 1/--status-hz)",
    )
    return ap


def check_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Bad usage ends in ``ap.error`` (exit 2)."""
    try:
        check_lcm_url(args.lcm_url)
    except ValueError as e:
        ap.error(str(e))
    if not 0 <= args.port <= 65535:
        ap.error(f"--port {args.port} is not a TCP port: must be in [0, 65535] (0: any free port)")
    if args.host != "localhost":
        try:
            ipaddress.IPv4Address(args.host)
        except ValueError:
            ap.error(f"--host {args.host!r} is not an IPv4 address (or localhost)")
    if not is_loopback(args.host) and not args.allow_remote:
        ap.error(
            f"--host {args.host} is not a loopback address: the console commands a laser; give --allow-remote"
            " to listen there anyway (see docs/console.md)"
        )
    if not 0.05 <= args.lost_after_s <= 60.0:
        ap.error(f"--lost-after-s {args.lost_after_s} must be in [0.05, 60] s")


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket (bound before the server starts: the port is known, --port 0 included)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(("127.0.0.1" if host == "localhost" else host, port))
        sock.listen(64)
    except OSError:
        sock.close()
        raise
    sock.set_inheritable(False)
    return sock


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    check_args(ap, args)

    import uvicorn

    from retherm.console.access import new_token
    from retherm.console.app import LOOPBACK_HOSTS, create_app
    from retherm.console.bridge import LcmBridge

    try:
        sock = listen(args.host, args.port)
    except OSError as e:
        print(f"console: cannot listen on {args.host}:{args.port}: {e}", file=sys.stderr)
        return 1
    port = sock.getsockname()[1]
    token = os.environ.get(TOKEN_ENV) or new_token()
    hosts = LOOPBACK_HOSTS if is_loopback(args.host) else (*LOOPBACK_HOSTS, args.host)
    app = create_app(LcmBridge(args.lcm_url), token, lost_after_s=args.lost_after_s, allowed_hosts=hosts)
    config = uvicorn.Config(app, log_level="warning", lifespan="on", timeout_graceful_shutdown=2, access_log=False)
    server = uvicorn.Server(config)

    # uvicorn catches SIGINT/SIGTERM to shut down, then raises them again with the handlers it found: these,
    # which only note them, so that a clean stop exits 0 (not by KeyboardInterrupt or a default SIGTERM).
    stopped_by = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, _f: stopped_by.append(s))
    print(f"console: engine on {args.lcm_url}", flush=True)
    print(f"console: open http://{args.host}:{port}/?token={token}", flush=True)
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
    if not server.started:
        print("console: the server did not start", file=sys.stderr)
        return 1
    print("console: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
