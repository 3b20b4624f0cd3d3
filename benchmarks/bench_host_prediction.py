#!/usr/bin/env python3
"""Does retherm-check-host predict what treating then measures? Runs the host check (retherm.host_check,
--check-s seconds), then treats shots of --shot-ms with the shipped config over LCM (the engine and the
plant as two processes, udpm ttl=0) for --run-s seconds, and prints the share of shots a host stall faulted
(transport.HOST_STALL_FAULTS) beside the check's projection, with their ratio. The issue's goal: within a
factor of 2.

    python benchmarks/bench_host_prediction.py [--check-s 60] [--run-s 600] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "python"))
from retherm import host_check  # noqa: E402
from retherm.processes import ProcessGroup  # noqa: E402
from retherm.transport import EngineClient, is_host_stall_fault  # noqa: E402
from tqdm import tqdm  # noqa: E402

URL = "udpm://239.255.76.74:7679?ttl=0"


def treat(config: str, run_s: float, shot_ms: float, logs: Path) -> dict:
    """Shots of `shot_ms` one after the other for `run_s`: how many, and how they ended."""
    counts = {"shots": 0, "done": 0, "host_stall": 0, "other": 0, "kinds": {}}
    with ProcessGroup(logs) as group:
        group.start_engine(config, URL)
        group.start_plant(20.0, 0.553, URL)
        client = EngineClient(URL)
        client.wait_for_status(5.0)
        client.spin(0.3)
        end = time.monotonic() + run_s
        with tqdm(total=int(run_s), desc="treating", unit="s", file=sys.stderr) as bar:
            t_last = time.monotonic()
            while time.monotonic() < end:
                out = client.shot(40.0, duration_ms=shot_ms)
                counts["shots"] += 1
                if out.outcome == "DONE":
                    counts["done"] += 1
                elif out.outcome == "FAULT":
                    counts["kinds"][out.fault] = counts["kinds"].get(out.fault, 0) + 1
                    counts["host_stall" if is_host_stall_fault(out) else "other"] += 1
                    client.reset()
                client.spin(0.1)  # the site cools between shots
                now = time.monotonic()
                bar.update(int(now - t_last))
                t_last = now - (now - t_last) % 1.0
        group.close()
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(REPO / "config" / "paper_pid.toml"), help="the shipped PID config")
    ap.add_argument("--check-s", type=int, default=60, help="seconds of the host check (default 60)")
    ap.add_argument("--run-s", type=float, default=600.0, help="seconds of treating (default 600)")
    ap.add_argument("--shot-ms", type=float, default=200.0, help="each shot's duration (default 200)")
    ap.add_argument("--out", help="directory for logs and host_prediction.json (default: a temporary one)")
    args = ap.parse_args(argv)
    if args.check_s < 1 or args.run_s <= 0 or args.shot_ms <= 0:
        ap.error("--check-s, --run-s and --shot-ms must be positive")
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="retherm-host-prediction-"))
    out.mkdir(parents=True, exist_ok=True)
    cyclictest = host_check.find_cyclictest()
    if cyclictest is None:
        print("cyclictest not found (Debian: apt-get install rt-tests)", file=sys.stderr)
        return 2
    check = host_check.run_check(URL, args.config, args.check_s, args.shot_ms, cyclictest=cyclictest)
    predicted = check["projection"]["fault_share"]
    counts = treat(args.config, args.run_s, args.shot_ms, out / "logs")
    measured = counts["host_stall"] / counts["shots"] if counts["shots"] else float("nan")
    ratio = measured / predicted if predicted > 0 else float("inf")
    result = {"check": check, "treated": counts, "predicted": predicted, "measured": measured, "ratio": ratio}
    (out / "host_prediction.json").write_text(json.dumps(result, indent=1, default=str))
    verdict = check["verdict"]["verdict"]
    print(f"host check ({args.check_s} s): verdict {verdict}, projected fault share {predicted:.1%}")
    print(
        f"treated {args.run_s:.0f} s: {counts['shots']} shots of {args.shot_ms:.0f} ms, {counts['done']} DONE, "
        f"{counts['host_stall']} faulted by host stalls, {counts['other']} otherwise ({counts['kinds']})"
    )
    print(f"measured {measured:.1%} against projected {predicted:.1%}: ratio {ratio:.2f} (goal: within 0.5-2)")
    print(f"logs and JSON: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
