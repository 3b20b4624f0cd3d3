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
from retherm.witness import HostWitness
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
    # The interlocks ([interlock] required, added to the config for these rows): the event's instant from the
    # plant's log (for a silent bridge: its last interlock message + timeout_ms) to the first 0 mW command.
    "interlock: foot switch released": (["--release-foot-at-ms", "20"], None, None, "interlock:foot", 1000),
    "interlock: key turned off": (["--key-off-at-ms", "20"], None, None, "interlock:key", 1000),
    "interlock: E-stop pressed": (["--press-estop-at-ms", "20"], None, None, "interlock:estop", 1000),
    "interlock: bridge silent (stale)": (["--interlock-silent-at-ms", "20"], None, None, "interlock:silent", 1000),
}
INTERLOCK_SECTION = "\n[interlock]\nrequired = true\ntimeout_ms = {timeout_ms}\narming_delay_ms = 100.0\n"
INTERLOCK_TIMEOUT_MS = 20.0
CONTROLLING = 2  # aom_command_t.STATE_CONTROLLING
INTERLOCK_CHANGE = re.compile(
    r"interlock: key (on|off), E-stop (released|pressed), foot switch (pressed|released) at (\d+) us"
)
INTERLOCK_SILENT = re.compile(r"interlock: silent from (\d+) us")


def interlock_event_us(kind: str, plant_log: str, traffic) -> int | None:
    """When the interlock event of `kind` happened, us: the plant's instant of the change, or for a silent
    bridge the instant its last message went stale."""
    if kind == "silent":
        m = INTERLOCK_SILENT.search(plant_log)
        if not m:
            return None
        last = max((u for u, *_ in traffic.interlock if u < int(m[1])), default=None)
        return None if last is None else last + int(INTERLOCK_TIMEOUT_MS * 1e3)
    for key, estop, foot, t in INTERLOCK_CHANGE.findall(plant_log):
        if (kind, key, estop, foot) in (("key", "off", "released", "pressed"), ("estop", "on", "pressed", "pressed")):
            return int(t)
        if kind == "foot" and foot == "released":
            return int(t)
    return None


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
        deadline = time.monotonic() + 2.0  # an interlock row: READY once the key has been on for its delay
        while origin.startswith("interlock") and client.status.readiness != 1 and time.monotonic() < deadline:
            client.spin(0.01)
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
    if origin.startswith("interlock:"):
        at = interlock_event_us(origin.split(":", 1)[1], text.get("plant", ""), traffic)
        if at is None:
            return None, True
        ours = [(u, p, state) for u, _, src, p, state in traffic.aom if src == source]
        loop = next((u for u, _, state in ours if state == CONTROLLING), None)
        if loop is None or any(loop < u < at and state != CONTROLLING for u, _, state in ours):
            return None, True  # the shot ended before the event (a host stall's fault): no figure
        off = next((u for u, p, _ in ours if u >= at - 1000 and p == 0.0), None)
        if off is None:
            return None, False
        return max(off - at, 0), emitted_after(traffic, off, source) == 0.0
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
    # The host-stall witness (retherm.witness, SCHED_FIFO sleepers beside the run): each figure is also given
    # over the runs in which it saw no stall, to tell this VM's stalls from the engine's detection.
    witness = HostWitness().__enter__()
    rows = {k: v for k, v in ROWS.items() if not args.rows or args.rows in k}
    if not rows:
        ap.error(f"--rows {args.rows!r} matches none of: {', '.join(ROWS)}")
    bar = tqdm(total=len(rows) * args.repeat, desc="injections", unit="shot")
    interlock_config = out / "interlock_required.toml"
    interlock_config.parent.mkdir(parents=True, exist_ok=True)
    interlock_config.write_text(
        Path(args.config).read_text() + INTERLOCK_SECTION.format(timeout_ms=INTERLOCK_TIMEOUT_MS)
    )
    for name, row in rows.items():
        config = str(interlock_config) if row[3].startswith("interlock") else args.config
        times, clean, quiet = [], True, []
        for i in range(args.repeat):
            t0 = time.monotonic()
            try:
                t, c = one(out / re.sub(r"\W+", "_", name) / str(i), args.lcm_url, config, row, client, rec)
            except TransportError as e:  # the engine did not come up: counted as a run without a figure
                print(f"{name} #{i}: {e}", file=sys.stderr)
                t, c = None, True
            if t is not None:
                times.append(t)
                if not witness.saw(t0, time.monotonic()):
                    quiet.append(t)
            clean = clean and c
            bar.update()
        results[name] = {
            "deadline_us": row[4],
            "n": len(times),
            "of": args.repeat,
            "clean": clean,
            "median_us": statistics.median(times) if times else None,
            "worst_us": max(times) if times else None,
            "p99_us": sorted(times)[min(len(times) - 1, int(0.99 * len(times)))] if times else None,
            "within_deadline": sum(t <= row[4] for t in times),
            "n_unstalled": len(quiet),
            "p99_unstalled_us": sorted(quiet)[min(len(quiet) - 1, int(0.99 * len(quiet)))] if quiet else None,
            "worst_unstalled_us": max(quiet) if quiet else None,
        }
    bar.close()
    rec.stop()
    witness.__exit__(None, None, None)
    print(
        f"\n{'fault':<40} {'deadline':>9} {'median':>8} {'p99':>8} {'worst':>8}  within  no emission after"
        "  (runs the witness saw no stall in: n, worst)"
    )
    for name, r in results.items():
        med = f"{r['median_us'] / 1000:.2f}" if r["median_us"] is not None else "-"
        p99 = f"{r['p99_us'] / 1000:.2f}" if r["p99_us"] is not None else "-"
        worst = f"{r['worst_us'] / 1000:.2f}" if r["worst_us"] is not None else "-"
        print(
            f"{name:<40} {r['deadline_us'] / 1000:7.1f}ms {med:>6}ms {p99:>6}ms {worst:>6}ms"
            f"  {r['within_deadline']:>2}/{r['of']:<3}  {'yes' if r['clean'] else 'NO':<17}"
            f"  {r['n_unstalled']}, {(r['worst_unstalled_us'] or 0) / 1000:.2f}ms"
        )
    (out / "safety.json").write_text(json.dumps(results, indent=1))
    print(f"logs and JSON: {out}")
    return 0 if all(r["n"] == r["of"] for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
