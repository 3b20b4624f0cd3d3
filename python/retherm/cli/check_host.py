"""Is this host fit to treat? Checks its real-time configuration and measures its stalls.

Reads what a lab's host must have (a PREEMPT_RT kernel, isolated cores, the
performance governor, SMT, RT throttling, ulimit -r and -l for a non-root
engine, the LCM multicast route), then runs for --seconds, side by side,
cyclictest (one thread per CPU at the engine's control priority) and a 3 kHz
LCM probe stream on the URL (udpm 239.255.X.Y, ttl=0: nothing leaves the host;
its own channel RETHERM_HOST_CHECK), and projects from the stalls measured the
share of shots (--shot-ms) that would fault on the config's OA timeout and
step gap ([supervisor] of --config). How: the module retherm.host_check and
docs/host_check.md.

Unfit when a check fails or the projected fault share exceeds
--max-fault-share. Exit status: 0 fit, 1 unfit, 2 bad usage (a bad option or
URL, a config the engine refuses, cyclictest missing: Debian's rt-tests).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from retherm import configs, host_check
from retherm.transport import DEFAULT_LCM_URL, check_lcm_url


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=int, default=60, help="how long to measure, s (default 60)")
    ap.add_argument("--shot-ms", type=float, default=200.0, help="the shot length projected for, ms (default 200)")
    ap.add_argument(
        "--max-fault-share",
        type=float,
        default=0.01,
        help="unfit above this projected share of faulted shots (default 0.01)",
    )
    ap.add_argument("--config", default=None, help=f"engine config (default: the shipped {configs.PAPER_PID})")
    ap.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help=f"LCM URL of the probe (default {DEFAULT_LCM_URL})")
    ap.add_argument(
        "--priority",
        type=int,
        default=host_check.CONTROL_PRIORITY,
        help=f"cyclictest's SCHED_FIFO priority (default {host_check.CONTROL_PRIORITY}, the engine's control thread)",
    )
    ap.add_argument("--cyclictest", default=None, help="cyclictest to run (default: on PATH, else /usr/bin/cyclictest)")
    ap.add_argument("--json", action="store_true", help="print one JSON object (checks, measurements, verdict)")
    return ap


def usage_problem(args) -> str:
    """What is wrong with the command line ('' if nothing)."""
    try:
        check_lcm_url(args.lcm_url)
    except ValueError as e:
        return str(e)
    if not 1 <= args.seconds <= 86400:
        return f"--seconds {args.seconds}: must be in [1, 86400]"
    if not (math.isfinite(args.shot_ms) and 0 < args.shot_ms <= 10000):
        return f"--shot-ms {args.shot_ms}: must be in (0, 10000]"
    if not (math.isfinite(args.max_fault_share) and 0 <= args.max_fault_share <= 1):
        return f"--max-fault-share {args.max_fault_share}: must be in [0, 1]"
    if not 1 <= args.priority <= 99:
        return f"--priority {args.priority}: a SCHED_FIFO priority is in [1, 99]"
    return ""


def _plain(x):
    """`x` with non-finite floats as None (strict JSON)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def format_report(report: dict) -> str:
    """The report as text for a terminal."""
    lines = [f"host check: {report['host']['kernel']} ({report['host']['cpus']} CPUs), config {report['config']}"]
    for c in report["checks"]:
        lines.append(f"  [{c['status']:>4}] {c['name']}: {c['reason']}")
    p = report["projection"]
    lines.append(
        f"  projection: {p['stalls']} stalls in {p['duration_s']:.1f} s (longest {p['longest_stall_ms']:.1f} ms),"
        f" {p['rate_per_s']:.3f}/s -> {100 * p['fault_share']:.2f} % of {p['shot_ms']:g} ms shots would fault"
        f" (95 % bound {100 * p['fault_share_upper95']:.2f} %; counted on the record itself"
        f" {100 * p['fault_share_windowed']:.2f} %)"
    )
    lines.append(f"  how: {p['method']}")
    v = report["verdict"]
    lines.append(f"verdict: {v['verdict'].upper()}")
    lines += [f"  - {r}" for r in v["reasons"]]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    problem = usage_problem(args)
    if problem:
        ap.error(problem)
    cyclictest = host_check.find_cyclictest(args.cyclictest)
    if cyclictest is None:
        where = args.cyclictest or "PATH or /usr/bin/cyclictest"
        print(f"check-host: cyclictest not found ({where}): install Debian's rt-tests", file=sys.stderr)
        return 2
    config = args.config or configs.config_path(configs.PAPER_PID)
    try:
        host_check.supervisor_limits(config)
    except Exception as e:  # noqa: BLE001 - the loader's own message names the file and the field
        print(f"check-host: the engine refuses {config}: {e}", file=sys.stderr)
        return 2
    report = host_check.run_check(
        args.lcm_url, config, args.seconds, args.shot_ms, args.max_fault_share, args.priority, cyclictest
    )
    if args.json:
        print(json.dumps(_plain(report), allow_nan=False))
    else:
        print(format_report(report))
    return 0 if report["verdict"]["fit"] else 1


if __name__ == "__main__":
    sys.exit(main())
