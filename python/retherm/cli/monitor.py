"""Watch a retherm engine: print each engine status change and each shot
result as it arrives (shot id, outcome, t_rise, M, T_ratio, peak power, fault
reason), and optionally write each shot's 1 kHz trace to CSV.

It only listens, so it works as well on a log replayed with lcm-logplayer as
on a live engine. Without --shots or --timeout-s it runs until Ctrl-C.

Exit status: 0 every shot result seen was DONE (also none), 1 some shot ended
in FAULT or was REJECTED, 2 bad usage, 3 fewer than --shots results arrived
within --timeout-s, 4 a trace could not be written (the monitor stops there).

Examples
--------
    python tools/monitor.py
    python tools/monitor.py --out traces/ --shots 10 --timeout-s 60
    lcm-logplayer --lcm-url='udpm://239.255.76.67:7667?ttl=0' run.lcmlog &
    python tools/monitor.py --out replayed/ --shots 3 --timeout-s 30
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

import lcm

from retherm.monitor import Monitor
from retherm.transport import DEFAULT_LCM_URL, check_lcm_url


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    ap.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help=f"LCM URL (default {DEFAULT_LCM_URL})")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write each shot's trace here as shot-<id>.csv (columns as tools/shot.py --out)",
    )
    ap.add_argument("--shots", type=int, default=None, metavar="N", help="stop after N shot results")
    ap.add_argument("--timeout-s", type=float, default=None, help="stop after this many seconds")
    args = ap.parse_args(argv)
    try:
        check_lcm_url(args.lcm_url)
    except ValueError as e:
        ap.error(str(e))
    if args.shots is not None and args.shots < 1:
        ap.error(f"--shots must be at least 1, got {args.shots}")
    if args.timeout_s is not None and not args.timeout_s > 0:
        ap.error(f"--timeout-s must be positive, got {args.timeout_s}")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        ap.error(f"--out {args.out} exists and is not a directory")
    if args.out is not None:  # created now: a directory that cannot be is said before the first shot, not at it
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            ap.error(f"--out {args.out}: cannot be created ({exc})")

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    monitor = Monitor(lcm.LCM(args.lcm_url), args.out)
    limits = [f"{args.shots} shots" if args.shots else "", f"{args.timeout_s:g} s" if args.timeout_s else ""]
    print(
        f"monitor: listening on {args.lcm_url}"
        + (f" for {' or '.join(x for x in limits if x)}" if any(limits) else " until Ctrl-C"),
        flush=True,
    )
    s = monitor.run(args.shots, args.timeout_s, should_stop=lambda: bool(stop))
    print(f"monitor: {s.line()}", flush=True)
    if s.write_error:
        print(f"monitor: {s.write_error}", file=sys.stderr)
        return 4
    if args.shots is not None and len(s.shots) < args.shots and not stop:
        print(
            f"monitor: only {len(s.shots)} of {args.shots} shot results within {args.timeout_s:g} s"
            f" (is the engine, or lcm-logplayer, publishing on {args.lcm_url}?)",
            file=sys.stderr,
        )
        return 3
    return 0 if s.all_done else 1


if __name__ == "__main__":
    sys.exit(main())
