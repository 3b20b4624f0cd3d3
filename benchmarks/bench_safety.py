#!/usr/bin/env python3
"""Detection times of the fault table, measured from outside: each fault is
injected --repeat times into the real engine and plant over LCM (the plant's
--inject modes, or SIGKILL/SIGSTOP of a process) during a shot of the paper's
PID with the shipped config, and the traffic recorded (retherm.recorder)
gives the time from the fault to the first 0 mW AOM command in FAULT (or, for
a dead engine, to the plant switching the laser off: its last command's lease, or its watchdog for a
bridge that ignores leases). A run gives no figure when its shot
had faulted before the injection (a host stall of this VM), or when this
process's recording lost OA pulses in the 50 ms before the fault (a loaded
host drops datagrams; the last recorded pulse is then not the probe's last).
Prints median and worst per row against the deadline, and writes JSON with --out. Asserts nothing (exit 0
when it measured, 1 when a run failed to produce its figure, 2 on bad usage).

    .venv/bin/python benchmarks/bench_safety.py --repeat 10
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

from retherm.processes import REPO, ProcessGroup
from retherm.recorder import TrafficRecorder, emitted_after, first_off_after, last_oa_before
from retherm.transport import EngineClient, TransportError
from tqdm import tqdm

INJECTED = re.compile(r"first injected sample at (-?\d+) us")
BRIDGE_OFF = re.compile(r"laser off at (\d+) us")  # the plant's lease expiry or watchdog line

# name: (plant --inject args, signal to the plant, signal to the engine, measured from, deadline us)
ROWS = {
    "probe silent (phase 0)": (["--inject", "silence", "--inject-at-ms", "20"], None, None, "last", 2500),
    "probe silent (phase 1/3)": (["--inject", "silence", "--inject-at-ms", "20.33"], None, None, "last", 2500),
    "probe silent (phase 2/3)": (["--inject", "silence", "--inject-at-ms", "20.67"], None, None, "last", 2500),
    "plant killed (SIGKILL)": ([], signal.SIGKILL, None, "last", 2500),
    "plant frozen (SIGSTOP)": ([], signal.SIGSTOP, None, "last", 2500),
    "NaN amplitude": (["--inject", "nan", "--inject-at-ms", "20"], None, None, "injected", 1000),
    "Inf amplitude": (["--inject", "inf", "--inject-at-ms", "20"], None, None, "injected", 1000),
    "pulse energy 0": (["--inject", "zero_energy", "--inject-at-ms", "20"], None, None, "injected", 1000),
    "negative amplitude": (["--inject", "negative", "--inject-at-ms", "20"], None, None, "injected", 1000),
    "sequence going back": (["--inject", "back", "--inject-at-ms", "20"], None, None, "injected", 1000),
    "3 impossible samples": (
        ["--inject", "zero_amplitude", "--inject-at-ms", "20", "--inject-count", "3"],
        None,
        None,
        "third",
        1000,
    ),
    # The engine gone: its last command's lease (at most [limits] command_lease_max_ms, 4 ms) switches the laser
    # off (deadline: the 4 ms maximum + 0.3 ms of transport, from the publication); a bridge that ignores
    # leases holds until its 5 ms watchdog.
    "engine killed (SIGKILL)": ([], None, signal.SIGKILL, "bridge", 4300),
    "engine frozen (SIGSTOP)": ([], None, signal.SIGSTOP, "bridge", 4300),
    "engine killed, bridge ignoring the lease": (["--ignore-lease"], None, signal.SIGKILL, "bridge", 5000),
    "engine frozen, bridge ignoring the lease": (["--ignore-lease"], None, signal.SIGSTOP, "bridge", 5000),
}


def recording_lost_samples(traffic, t_us: int, window_us: int = 50_000) -> bool:
    """Whether the recorded OA pulses of the `window_us` up to `t_us` have a gap in
    their sequence numbers: the probe publishes every pulse, so a gap is a pulse
    this process did not receive (a loaded host drops UDP datagrams)."""
    seqs = sorted(seq for u, seq, *_ in traffic.oa if t_us - window_us <= u <= t_us)
    return any(b - a != 1 for a, b in zip(seqs, seqs[1:]))


def one(logs: Path, url: str, config: str, row, client: EngineClient, rec: TrafficRecorder):
    """(detection time in us or None, no emission after the fault). The client
    and the recorder serve every run (pylcm cannot close an LCM instance; a
    new pair per run made the Python process crash after about 85 runs)."""
    inject, plant_sig, engine_sig, origin, _ = row
    client.spin(0.05)  # what the previous run's engine said last
    rec.clear()
    with ProcessGroup(logs) as group:
        engine = group.start_engine(config, url, ["--status-hz", "20"])
        plant = group.start_plant(20.0, 0.553, url, extra=inject)
        client.wait_for_status(5.0)
        client.spin(0.15)
        source = client.status.source_id
        sid = client.request_shot(40.0, 100.0)
        signalled_us = None
        if plant_sig or engine_sig:
            client.spin(0.03)
            signalled_us = time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000  # the stamps' clock
            os.kill((plant if plant_sig else engine).popen.pid, plant_sig or engine_sig)
            if engine_sig == signal.SIGSTOP:
                time.sleep(0.05)
                os.kill(engine.popen.pid, signal.SIGKILL)
        client.wait_result(sid, 1.0)
        client.spin(0.05)
        traffic = rec.snapshot()
        if plant_sig == signal.SIGSTOP:
            os.kill(plant.popen.pid, signal.SIGKILL)  # a frozen process would take the full close timeouts
        group.close()
    text = {p.stem: p.read_text().split("--- ")[-1] for p in logs.glob("*.log")}
    if origin == "bridge":
        m = BRIDGE_OFF.search(text.get("plant", ""))
        if not m:
            return None, True
        tripped = int(m[1])
        last = max((u for u, _, src, *_ in traffic.aom if u < tripped and src == source), default=None)
        return (tripped - last if last else None), True
    off = first_off_after(traffic, 0, source)
    if off is None:
        return None, False
    clean = emitted_after(traffic, off, source) == 0.0
    if origin == "last":
        m = INJECTED.search(text.get("plant", ""))
        began_us = int(m[1]) if m else signalled_us  # when the probe fell silent, or the plant was signalled
        if began_us is not None and 0 <= off < began_us:  # the shot faulted before: a host stall
            return None, clean
        last = last_oa_before(traffic, off)
        if last is None or recording_lost_samples(traffic, last):
            return None, clean  # the recorder missed pulses before the fault: its last one is not the probe's
        return off - last, clean
    m = INJECTED.search(text.get("plant", ""))
    if not m or int(m[1]) < 0:
        return None, clean
    start = int(m[1]) + (667 if origin == "third" else 0)
    return off - start, clean


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5, help="injections per row (default 5)")
    ap.add_argument("--config", default=str(REPO / "config" / "paper_pid.toml"))
    ap.add_argument("--lcm-url", default="udpm://239.255.76.72:7677?ttl=0")
    ap.add_argument("--out", help="directory for logs and safety.json (default: a temporary one)")
    ap.add_argument("--rows", help="only the rows whose name contains this text (default: all)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="retherm-safety-"))
    results = {}
    client = EngineClient(args.lcm_url)
    rec = TrafficRecorder(args.lcm_url).__enter__()
    rows = {k: v for k, v in ROWS.items() if not args.rows or args.rows in k}
    if not rows:
        ap.error(f"--rows {args.rows!r} matches none of: {', '.join(ROWS)}")
    bar = tqdm(total=len(rows) * args.repeat, desc="injections", unit="shot")
    for name, row in rows.items():
        times, clean = [], True
        for i in range(args.repeat):
            try:
                t, c = one(out / re.sub(r"\W+", "_", name) / str(i), args.lcm_url, args.config, row, client, rec)
            except TransportError as e:  # the engine did not come up: counted as a run without a figure
                print(f"{name} #{i}: {e}", file=sys.stderr)
                t, c = None, True
            if t is not None:
                times.append(t)
            clean = clean and c
            bar.update()
        results[name] = {
            "deadline_us": row[4],
            "n": len(times),
            "of": args.repeat,
            "clean": clean,
            "median_us": statistics.median(times) if times else None,
            "worst_us": max(times) if times else None,
            "within_deadline": sum(t <= row[4] for t in times),
        }
    bar.close()
    rec.stop()
    print(f"\n{'fault':<28} {'deadline':>9} {'median':>8} {'worst':>8}  within  no emission after")
    for name, r in results.items():
        med = f"{r['median_us'] / 1000:.2f}" if r["median_us"] is not None else "-"
        worst = f"{r['worst_us'] / 1000:.2f}" if r["worst_us"] is not None else "-"
        print(
            f"{name:<28} {r['deadline_us'] / 1000:7.1f}ms {med:>6}ms {worst:>6}ms"
            f"  {r['within_deadline']:>2}/{r['of']:<3}  {'yes' if r['clean'] else 'NO'}"
        )
    (out / "safety.json").write_text(json.dumps(results, indent=1))
    print(f"logs and JSON: {out}")
    return 0 if all(r["n"] == r["of"] for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
