"""Start the engine and a simulated plant over LCM (and lcm-logger, and the
operator console, if asked), run until Ctrl-C (or --run-s), then stop them all
cleanly.

With --console, the operator console (retherm.console) serves the engine on
http://127.0.0.1:PORT/ (--console-port, default 8765); the URL to open, with
its access token, is printed once it listens.

The executables are found as retherm.processes.executable says: --bin-dir,
else $RETHERM_BIN_DIR, else $RETHERM_BUILD_DIR; else those installed with the
package, the checkout's build/, PATH.

Before anything starts, the host's fitness to treat is checked for
--host-check-s seconds (retherm-check-host's checks and measurement,
retherm.host_check): on an unfit host launch refuses to start, printing the
reasons, unless --allow-unfit-host is given (then it says in one line that it
proceeds on an unfit host).

Exit status: 0 after a clean stop, 1 if a process died or failed to start or
the host is unfit (without --allow-unfit-host), 2 on bad usage (the config is
checked by the engine, --check, before anything starts; a site value the plant
refuses is bad usage too).
"""

from __future__ import annotations

import argparse
import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from retherm import configs, host_check
from retherm.outputs import dir_problem
from retherm.processes import BIN_DIR_ENV, ProcessGroup, executable
from retherm.transport import DEFAULT_LCM_URL, EngineClient, TransportError, check_lcm_url


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=None, help=f"engine config (TOML; default: the shipped {configs.PAPER_PID})")
    ap.add_argument("--tau-ms", type=float, default=22.0, help="site time constant, ms (default 22)")
    ap.add_argument("--kappa", type=float, default=0.837, help="site static gain, degC/mW (default 0.837)")
    ap.add_argument("--noise-c", type=float, default=0.0, help="OA noise, degC equivalent (default 0)")
    ap.add_argument("--seed", type=int, default=1, help="plant noise seed")
    ap.add_argument("--room-c", type=float, default=20.0, help="room (start) temperature, degC")
    ap.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help=f"LCM URL (default {DEFAULT_LCM_URL})")
    ap.add_argument("--log", metavar="DIR", help="record all LCM traffic (lcm-logger) and the processes' output here")
    ap.add_argument("--no-plant", action="store_true", help="start the engine only (for real hardware bridges)")
    ap.add_argument("--console", action="store_true", help="also start the operator console (a web page)")
    ap.add_argument("--console-port", type=int, default=8765, help="the console's TCP port on 127.0.0.1 (default 8765)")
    ap.add_argument("--run-s", type=float, default=0.0, help="stop by itself after this many seconds (0: Ctrl-C)")
    ap.add_argument(
        "--bin-dir",
        type=Path,
        default=None,
        help=f"directory with retherm-engine and retherm-plant (default: ${BIN_DIR_ENV}, or see above)",
    )
    ap.add_argument(
        "--host-check-s",
        type=int,
        default=2,
        help="seconds of the host check before starting (default 2; retherm-check-host measures longer)",
    )
    ap.add_argument(
        "--allow-unfit-host",
        action="store_true",
        help="start even on a host the check finds unfit to treat (a VM, tests), saying so",
    )
    return ap


def usage_problem(args) -> str:
    """What is wrong with the command line ('' if nothing)."""
    try:
        check_lcm_url(args.lcm_url)
    except ValueError as e:
        return str(e)
    if not 1 <= args.console_port <= 65535:
        return f"--console-port {args.console_port} is not a TCP port: must be in [1, 65535]"
    if not (math.isfinite(args.run_s) and args.run_s >= 0):
        return f"--run-s {args.run_s}: must be a finite number of seconds >= 0 (0: until Ctrl-C)"
    if not 1 <= args.host_check_s <= 3600:
        return f"--host-check-s {args.host_check_s}: must be in [1, 3600] seconds"
    return dir_problem(args.log, "--log")


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    problem = usage_problem(args)
    if problem:
        ap.error(problem)
    config = args.config or configs.config_path(configs.PAPER_PID)
    refused = _config_refused(config, args.bin_dir)
    if refused:
        print(f"launch: {refused}", file=sys.stderr)
        return 2
    unfit = _host_gate(args, config)
    if unfit:
        return unfit

    stop = {"flag": False}

    def on_signal(_sig, _frame):
        stop["flag"] = True

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):  # Ctrl-C, kill, closed terminal
        signal.signal(sig, on_signal)
    return _run(args, config, stop)


def _exit_status(dead) -> int:
    """2 if a child refused its arguments, else 1."""
    return 2 if any(c.popen.returncode == 2 for c in dead) else 1


def _run(args, config, stop: dict) -> int:
    """Start the processes, run until `stop["flag"]` (or --run-s, or a child's death), stop them."""
    log_dir = Path(args.log) if args.log else None
    with ProcessGroup(log_dir, args.bin_dir) as group:
        try:
            if log_dir:
                # one log per run, never overwriting an earlier one
                stamp = time.strftime("%Y%m%d-%H%M%S")
                group.start_logger(log_dir / f"retherm-{stamp}.lcmlog", args.lcm_url)
            group.start_engine(config, args.lcm_url)
            if not args.no_plant:
                group.start_plant(args.tau_ms, args.kappa, args.lcm_url, args.noise_c, args.seed, args.room_c)
            with EngineClient(args.lcm_url) as client:
                client.wait_for_status(5.0)
            console_url = _start_console(group, args.lcm_url, args.console_port) if args.console else None
        except (FileNotFoundError, FileExistsError, TransportError) as e:
            print(f"launch: {e}", file=sys.stderr)
            dead = group.dead()
            for c in dead:
                print(f"launch: {c.name} exited with status {c.popen.returncode}", file=sys.stderr)
            return _exit_status(dead)
        names = ", ".join(c.name for c in group.children)
        print(f"launch: running {names} on {args.lcm_url}; Ctrl-C to stop", flush=True)
        if console_url:
            print(f"launch: console at {console_url}", flush=True)
        end = time.monotonic() + args.run_s if args.run_s > 0 else None
        while not stop["flag"] and (end is None or time.monotonic() < end):
            dead = group.dead()
            if dead:
                for c in dead:
                    print(
                        f"launch: {c.name} exited with status {c.popen.returncode}; stopping the rest", file=sys.stderr
                    )
                return _exit_status(dead)
            time.sleep(0.1)
        codes = group.close()
    print("launch: stopped " + ", ".join(f"{k} ({v})" for k, v in codes.items()))
    return 0 if all(v == 0 for v in codes.values()) else 1


def _host_gate(args, config) -> int:
    """0 to go on after the host check (a fit host, or an unfit one with --allow-unfit-host, said in one
    line); 1 for an unfit host without it (the reasons printed), 2 for a config the loader refuses."""
    cyclictest = host_check.find_cyclictest()
    try:
        report = host_check.run_check(
            args.lcm_url, config, args.host_check_s, cyclictest=cyclictest, progress=sys.stderr.isatty()
        )
    except (RuntimeError, ValueError) as e:  # the config loader's message names the file and the field
        print(f"launch: the host check could not run: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # its children are stopped by the check itself
        print("launch: interrupted during the host check; nothing started", file=sys.stderr)
        return 1
    reasons = report["verdict"]["reasons"]
    if cyclictest is None:
        reasons.insert(0, "cyclictest not found (Debian's rt-tests): the host's stalls were not measured")
    if not reasons:
        return 0
    if args.allow_unfit_host:
        print(f"launch: proceeding on an unfit host (--allow-unfit-host): {'; '.join(reasons)}", file=sys.stderr)
        return 0
    print("launch: this host is unfit to treat; nothing started (retherm-check-host says more):", file=sys.stderr)
    for r in reasons:
        print(f"launch:   - {r}", file=sys.stderr)
    print("launch: --allow-unfit-host starts anyway (simulation, tests)", file=sys.stderr)
    return 1


def _config_refused(config, bin_dir) -> str:
    """The engine's reason for refusing `config` (its --check), '' if it loads; nothing is started."""
    try:
        engine = executable("retherm-engine", bin_dir)
    except FileNotFoundError:
        return ""  # said by the start that follows, with where it was looked for
    r = subprocess.run([str(engine), "--config", str(config), "--check"], capture_output=True, text=True, timeout=30)
    if r.returncode == 0:
        return ""
    return f"the engine refuses {config}: {(r.stderr or r.stdout).strip()}"


def _start_console(group: ProcessGroup, url: str, port: int, timeout_s: float = 15.0) -> str:
    """Start the console and wait until it listens; the URL to open (with its access token)."""
    from retherm.console.access import new_token

    with socket.socket() as probe:  # a port already taken is said so, not mistaken for the console listening
        try:
            probe.bind(("127.0.0.1", port))
        except OSError as e:
            raise TransportError(f"the console cannot listen on 127.0.0.1:{port}: {e}") from e
    token = new_token()
    child = group.start_console(url, port, token)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if child.popen.poll() is not None:
            raise TransportError(f"the console exited with status {child.popen.returncode} (is port {port} in use?)")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return f"http://127.0.0.1:{port}/?token={token}"
        except OSError:
            time.sleep(0.1)
    raise TransportError(f"the console did not listen on 127.0.0.1:{port} within {timeout_s:g} s")


if __name__ == "__main__":
    sys.exit(main())
